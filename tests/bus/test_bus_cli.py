"""`quadftc router` and `quadftc plant` as real processes; the plant hosts the built-in FMU."""

from __future__ import annotations

import contextlib
import queue
import signal
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
from tests.bus.bus_helpers import assert_same_flight
from tests.bus.toy import (
    N_DEFAULT,
    ToyController,
    fly_inprocess,
    reference_quadrotor,
    toy_factory,
)

from quadftc.bus.ctrl_node import ControllerRun, wait_for_plant
from quadftc.bus.messages import Phase, RunRequest
from quadftc.bus.plant_node import PlantNode
from quadftc.bus.session import (
    BusConfig,
    loopback_endpoint,
    loopback_peer,
    open_session,
)
from quadftc.plant.fmu_factory import FmuFactory
from quadftc.plant.interface import InitialState

ROOT = Path(__file__).resolve().parents[2]
START_TIMEOUT = 30.0


@contextlib.contextmanager
def quadftc(*args):
    """Run `python -m quadftc.cli ARGS`; yields (process, first stdout line); SIGTERM at the end."""
    proc = subprocess.Popen(
        [sys.executable, "-X", "faulthandler", "-m", "quadftc.cli", *args],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    lines: queue.Queue[str] = queue.Queue()
    threading.Thread(target=lambda: [lines.put(line) for line in proc.stdout], daemon=True).start()
    try:
        try:
            first = lines.get(timeout=START_TIMEOUT)
        except queue.Empty:
            raise AssertionError(f"quadftc {' '.join(args)} printed nothing; stderr: {proc.stderr.read()}") from None
        yield proc, first
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=10.0)
        except subprocess.TimeoutExpired:  # show where it hung (-X faulthandler dumps the threads)
            proc.send_signal(signal.SIGABRT)
            proc.wait()
            raise AssertionError(f"quadftc {' '.join(args)} did not stop; stderr: {proc.stderr.read()}") from None


def fly(session, request, plant, ctl=None):
    ctl = ctl or ToyController(dt=request.dt)
    run = ControllerRun(session, request, ctl.inner, N_DEFAULT, outer=ctl.outer, plant=plant)
    try:
        run.start(10.0)
        return run.run()
    finally:
        run.close()


def test_router_subcommand_routes_a_run_between_two_clients():
    ep = loopback_endpoint()
    with quadftc("router", "--listen", ep) as (proc, first):
        assert "router" in first and ep in first
        client = BusConfig(mode="client", connect=(ep,))
        with open_session(client) as plant_side, open_session(client) as ctrl_side:
            node = PlantNode(plant_side, "routed", toy_factory).start()
            try:
                assert wait_for_plant(ctrl_side, "routed", 10.0)
                request = RunRequest(run_id="via-router", dt=0.02, n_steps=200)
                outcome = fly(ctrl_side, request, "routed")
            finally:
                node.close()
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=10.0) == 0
    ctl = ToyController()
    ref = fly_inprocess(reference_quadrotor(), ctl.outer, ctl.inner, N_DEFAULT, 200)
    assert outcome.phase is Phase.done
    assert_same_flight(outcome.states, ref.states)


def test_plant_subcommand_hosts_the_fmu_and_matches_the_inprocess_loop(quadrotor_fmu):
    from quadftc.plant.runner import FmuPlant

    ep = loopback_endpoint()
    initial = InitialState(p=np.array([0.1, 0.0, 0.0]))
    request = RunRequest(run_id="fmu", dt=0.02, n_steps=100, initial=initial)
    with quadftc("plant", "--fmu", str(quadrotor_fmu), "--listen", ep, "--name", "fmu") as (proc, first):
        assert "fmu" in first
        with open_session(loopback_peer(ep)) as session:
            assert wait_for_plant(session, "fmu", 10.0)
            outcome = fly(session, request, "fmu")
            again = fly(session, RunRequest(run_id="fmu2", dt=0.02, n_steps=100, initial=initial), "fmu")  # reset
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=10.0) == 0
    ctl = ToyController()
    with FmuPlant(quadrotor_fmu, dt=0.02, initial=initial) as plant:
        ref = fly_inprocess(plant, ctl.outer, ctl.inner, N_DEFAULT, 100)
    assert outcome.phase is Phase.done and again.phase is Phase.done
    assert_same_flight(outcome.states, ref.states)
    assert_same_flight(again.states, ref.states)


def test_plant_subcommand_fails_fast_on_a_bad_fmu(tmp_path):
    bad = tmp_path / "nothing.fmu"
    bad.write_bytes(b"not a zip")
    cmd = [sys.executable, "-m", "quadftc.cli", "plant", "--fmu", str(bad), "--listen", loopback_endpoint()]
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=START_TIMEOUT)
    assert proc.returncode == 2 and "cannot load the FMU" in proc.stderr


def test_fmu_factory_reuses_its_instance_per_dt(quadrotor_fmu):
    factory = FmuFactory(quadrotor_fmu)
    try:
        first = factory(RunRequest(run_id="a", dt=0.02, n_steps=1))
        first.step(np.full(4, 6.0))
        second = factory(RunRequest(run_id="b", dt=0.02, n_steps=1))
        assert second is first and second.k == 0
        third = factory(RunRequest(run_id="c", dt=0.01, n_steps=1))
        assert third is not first and first.closed and third.dt == 0.01
    finally:
        factory.close()
