"""The lock-step protocol across processes (multiprocessing spawn, TCP loopback): bit-for-bit
against the in-process loop, and what happens when either side is killed (SIGKILL)."""

from __future__ import annotations

import contextlib
import os
import signal
import threading
import time

import numpy as np
import pytest
from tests.bus.bus_helpers import assert_same_flight
from tests.bus.toy import (
    N_DEFAULT,
    ToyController,
    fly_inprocess,
    fly_toy_controller,
    paper_like_faults,
    reference_quadrotor,
    serve_toy_plant,
    toy_factory,
)

from quadftc.bus import codec, keys
from quadftc.bus.ctrl_node import ControllerRun, wait_for_plant
from quadftc.bus.embedded import fly_embedded
from quadftc.bus.messages import Phase, RunRequest, SafetyPolicy
from quadftc.bus.plant_node import PlantNode
from quadftc.bus.session import BusConfig, loopback_peer, open_session
from quadftc.params import QuadrotorParams
from quadftc.plant.interface import InitialState

SPAWN_TIMEOUT = 30.0  # a fresh interpreter imports numpy and zenoh: seconds on a loaded box


@contextlib.contextmanager
def listening(endpoint):
    with open_session(BusConfig(listen=(endpoint,))) as session:
        yield session


def test_plant_in_another_process_reproduces_the_inprocess_loop_bit_for_bit(endpoint, spawn):
    request = RunRequest(run_id="proc", dt=0.02, n_steps=1500, initial=InitialState(p=np.array([0.0, 0.3, -0.2])))
    faults_at = paper_like_faults(750)
    with listening(endpoint) as session:
        proc = spawn(serve_toy_plant, loopback_peer(endpoint), "toyp", 1)
        assert wait_for_plant(session, "toyp", SPAWN_TIMEOUT)
        ctl = ToyController()
        run = ControllerRun(session, request, ctl.inner, N_DEFAULT, outer=ctl.outer, plant="toyp", faults_at=faults_at)
        try:
            run.start(5.0)
            outcome = run.run()
            final = run.wait_plant_final(5.0)
        finally:
            run.close()
        proc.join(10.0)
    assert proc.exitcode == 0
    assert outcome.phase is Phase.done and outcome.rejects == {}
    ref_ctl = ToyController()
    ref = fly_inprocess(
        reference_quadrotor(initial=request.initial), ref_ctl.outer, ref_ctl.inner, N_DEFAULT, 1500, faults_at=faults_at
    )
    assert_same_flight(outcome.states, ref.states)
    assert final is not None and final.phase is Phase.done and final.stats["steps"] == 1500
    assert final.stats["delay"]["n"] == 1500 and final.rejects == {}


def test_killing_the_plant_process_is_detected_within_a_second(endpoint, spawn):
    request = RunRequest(run_id="kill", dt=0.02, n_steps=1000)
    killed_at = []
    with listening(endpoint) as session:
        proc = spawn(serve_toy_plant, loopback_peer(endpoint), "victim", 1)
        assert wait_for_plant(session, "victim", SPAWN_TIMEOUT)

        def on_state(state):
            if state.k == 100:
                os.kill(proc.pid, signal.SIGKILL)
                killed_at.append(time.monotonic())

        ctl = ToyController()
        run = ControllerRun(session, request, ctl.inner, N_DEFAULT, outer=ctl.outer, plant="victim", on_state=on_state)
        try:
            run.start(5.0)
            outcome = run.run()
            ended_at = time.monotonic()
        finally:
            run.close()
    proc.join(10.0)
    assert proc.exitcode == -signal.SIGKILL
    assert outcome.phase is Phase.failed and outcome.reason == "plant_lost"
    assert outcome.detected_at - killed_at[0] < 1.0 and ended_at - killed_at[0] < 1.0
    assert len(outcome.states) == 101 and outcome.states[-1].k == 100  # the telemetry up to the loss is kept


@pytest.mark.realtime
def test_killing_the_controller_process_makes_the_plant_watchdog_act(endpoint, spawn):
    request = RunRequest(run_id="orphan", dt=0.02, n_steps=150, speed=5.0, watchdog_s=0.3, safety=SafetyPolicy.hover)
    reached = threading.Event()
    with listening(endpoint) as session:
        node = PlantNode(session, "toy", toy_factory).start()
        spy = session.declare_subscriber(
            keys.state(request.run_id), lambda s: codec.decode_state(s.payload.to_bytes()).k >= 20 and reached.set()
        )
        try:
            proc = spawn(fly_toy_controller, loopback_peer(endpoint), "toy", codec.encode_run_request(request))
            assert reached.wait(SPAWN_TIMEOUT)
            os.kill(proc.pid, signal.SIGKILL)
            assert node.wait_finished(1, 10.0)
        finally:
            spy.undeclare()
            node.close()
    run = node.finished[0]
    kinds = [e.kind for e in run.events]
    assert run.phase is Phase.done and kinds == ["watchdog", "run_done"]
    trip = run.events[0]
    assert trip.detail["policy"] == "hover" and 20 <= trip.k <= 60
    assert run.stats.safety_steps == 150 - trip.k
    hover_thrust = QuadrotorParams().m * QuadrotorParams().g
    assert run.plant.state().thrust == pytest.approx(hover_thrust, rel=1e-12)  # m g / 4 on each rotor


@pytest.mark.parametrize("separate_process", [False, True])
def test_fly_embedded_is_the_inprocess_flight(separate_process):
    request = RunRequest(run_id=f"emb{int(separate_process)}", dt=0.02, n_steps=300)
    ctl = ToyController()
    outcome = fly_embedded(
        request, toy_factory, ctl.inner, N_DEFAULT, outer=ctl.outer, separate_process=separate_process
    )
    ref_ctl = ToyController()
    ref = fly_inprocess(reference_quadrotor(), ref_ctl.outer, ref_ctl.inner, N_DEFAULT, 300)
    assert outcome.phase is Phase.done
    assert_same_flight(outcome.states, ref.states)
    assert outcome.plant_status is not None and outcome.plant_status.phase is Phase.done
    assert len(outcome.inner_samples) == 300 and len(outcome.estimates) == 300


def test_a_plant_process_that_dies_at_start_reports_its_own_error():
    """The child's exception reaches the run's error, not only the child's stderr, and without the
    wait of the start timeout."""
    from quadftc.bus.embedded import _embedded_plant
    from quadftc.bus.lockstep import PlantUnavailable
    from quadftc.bus.session import BusConfig, loopback_endpoint, open_session
    from quadftc.plant.fmu_factory import FmuFactory

    unreachable = BusConfig(connect=("udp/999.1.1.1:1",))  # no such address: its session cannot open
    with open_session(BusConfig(listen=(loopback_endpoint(),))) as session:
        t0 = time.monotonic()
        with pytest.raises(PlantUnavailable) as caught:
            with _embedded_plant(session, unreachable, "doomed", FmuFactory(), 30.0):
                pass
    assert time.monotonic() - t0 < 20.0  # the child's end ended the wait, not the 30 s timeout
    message = str(caught.value)
    assert message.startswith("the plant process ended before it came up (exit code 1: ZError: "), message
