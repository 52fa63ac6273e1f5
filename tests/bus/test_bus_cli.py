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


def test_plant_subcommand_refuses_a_vehicle_the_controller_cannot_model(tmp_path, quadrotor_fmu):
    import json

    from quadftc.plant import mapping as sig

    signals = (*sig.ROTOR_COMMANDS, *sig.STATE, *sig.PARAMETERS)
    mapping = tmp_path / "huge.json"  # 20 t: past the 10 t a vehicle may weigh
    mapping.write_text(json.dumps({"signals": {s: s for s in signals}, "parameters": {"m": 2e4}}))
    cmd = [sys.executable, "-m", "quadftc.cli", "plant", "--fmu", str(quadrotor_fmu), "--mapping", str(mapping)]
    proc = subprocess.run(
        [*cmd, "--listen", loopback_endpoint()], capture_output=True, text=True, timeout=START_TIMEOUT
    )
    assert proc.returncode == 2 and proc.stdout == ""  # it never served
    said = (
        "quadftc plant: the FMU's vehicle parameters are out of range: m: Input should be less than or equal to 10000"
    )
    assert proc.stderr == said + "\n"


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


def test_run_on_a_remote_node_models_its_vehicle_and_refuses_what_it_cannot_take(tmp_path, quadrotor_fmu):
    import json

    from quadftc.plant import mapping as sig

    # rotor commands, the state and the start, the Table 1 parameters: no wind or mass-rate inputs
    signals = (*sig.ROTOR_COMMANDS, *sig.STATE, *sig.INITIAL_STATE, *sig.PARAMETERS)
    mapping = tmp_path / "rig.json"
    mapping.write_text(json.dumps({"signals": {s: s for s in signals}, "parameters": {"m": 2.75}}))
    ep = loopback_endpoint()
    node = ("plant", "--fmu", str(quadrotor_fmu), "--mapping", str(mapping), "--listen", ep, "--name", "rig")
    run = [sys.executable, "-m", "quadftc.cli", "run", "--transport", "zenoh", "--connect", ep, "--plant", "rig"]
    out = tmp_path / "m.json"
    with quadftc(*node, "--t-max", "9") as (_, first):
        assert "rig" in first
        refused = subprocess.run([*run, "--scenario", "gust"], capture_output=True, text=True, timeout=60)
        flown = subprocess.run(
            [*run, "--scenario", "hover", "--duration", "0.5", "--json", str(out)], capture_output=True, text=True
        )
    assert refused.returncode == 2 and refused.stdout == "", refused.stderr  # nothing was flown
    assert refused.stderr.startswith("quadftc run: a gust fault cannot be applied to plant 'rig' (remote node)")
    assert flown.returncode == 0, flown.stderr
    vehicle = json.loads(out.read_text())["vehicle"]
    assert (vehicle["m"], vehicle["source"]["m"]) == (2.75, "fmu")  # what the node's FMU flies
    assert (vehicle["T_max"], vehicle["source"]["T_max"]) == (9.0, "node")
