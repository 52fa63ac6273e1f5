"""Dropped and delayed Zenoh samples (ChaosConfig on the plant node's incoming commands, seeded):
each ends in the protocol's documented behaviour. Real plant node and controller, two Zenoh
sessions on TCP loopback, the toy plant (cheap: these tests share two cores)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from tests.bus.toy import N_DEFAULT, ToyController, fly_inprocess, reference_quadrotor, toy_factory
from tests.service.helpers import REPO

from quadftc.bus.chaos import ChaosConfig
from quadftc.bus.ctrl_node import ControllerRun, wait_for_plant
from quadftc.bus.messages import Phase, RunRequest, SafetyPolicy
from quadftc.bus.plant_node import PlantNode
from quadftc.plant.interface import InitialState

INITIAL = InitialState(p=np.array([0.2, -0.1, 0.0]), q=np.array([0.01, 0.0, 0.0]))


def fly(pair, request, chaos):
    a, b = pair
    ctl = ToyController(dt=request.dt)
    node = PlantNode(a, "toy", toy_factory, chaos=chaos).start()
    try:
        assert wait_for_plant(b, "toy", 5.0)
        run = ControllerRun(b, request, ctl.inner, N_DEFAULT, outer=ctl.outer, plant="toy")
        try:
            run.start(5.0)
            outcome = run.run()
            final = run.wait_plant_final(5.0)
        finally:
            run.close()
        assert node.wait_finished(1, 10.0)
        return outcome, final, node.finished[0]
    finally:
        node.close()


def states_bytes(states) -> bytes:
    return b"".join(np.concatenate(([s.k, s.t], s.p, s.v, s.q, s.omega)).tobytes() for s in states)


@pytest.mark.realtime
def test_realtime_drops_are_held_commands_and_the_run_flies_on(pair):
    request = RunRequest(run_id="chaos-rt", dt=0.02, n_steps=100, initial=INITIAL, speed=1.0, realtime=True)
    outcome, final, plant_run = fly(pair, request, ChaosConfig(drop=0.2, delay_ms=2.0, seed=7))
    stats = plant_run.stats
    assert outcome.phase is Phase.done and final.phase is Phase.done
    assert len(outcome.states) == 101  # every step flown, on the wall clock
    assert 5 <= stats.chaos_dropped <= 40  # seeded: 20 % of 100 commands (binomial, far inside)
    # sample-and-hold: every step whose command was dropped flew on the previous one
    assert stats.held_steps >= stats.chaos_dropped
    assert final.stats["chaos_dropped"] == stats.chaos_dropped and final.stats["held_steps"] == stats.held_steps


@pytest.mark.realtime
def test_the_same_seed_drops_the_same_commands(pair):
    request = RunRequest(run_id="chaos-seed", dt=0.02, n_steps=60, initial=INITIAL, speed=2.0, realtime=True)
    counts = [fly(pair, request, ChaosConfig(drop=0.3, seed=11))[2].stats.chaos_dropped for _ in range(2)]
    assert counts[0] == counts[1] > 0  # one draw per command received, in order


def test_lockstep_delays_slow_the_flight_but_do_not_change_it(pair):
    request = RunRequest(run_id="chaos-ls", dt=0.02, n_steps=200, initial=INITIAL)
    outcome, _, plant_run = fly(pair, request, ChaosConfig(delay_ms=3.0, seed=1))
    ctl = ToyController(dt=request.dt)
    ref = fly_inprocess(reference_quadrotor(request.dt, INITIAL), ctl.outer, ctl.inner, N_DEFAULT, request.n_steps)
    assert outcome.phase is Phase.done and plant_run.stats.chaos_delayed == 200
    assert states_bytes(outcome.states) == states_bytes(ref.states)  # bit for bit
    assert plant_run.stats.delay.all and min(plant_run.stats.delay.all) >= 3000  # each command >= 3 ms late [us]


def test_lockstep_drop_trips_the_watchdog_into_the_safety_policy(pair):
    # Lock-step has no retransmission: a dropped command stalls the step until the plant's watchdog
    # flies the safety command (here: stop, so the run ends failed and the controller hears why).
    request = RunRequest(
        run_id="chaos-dog", dt=0.02, n_steps=200, initial=INITIAL, watchdog_s=0.2, safety=SafetyPolicy.stop
    )
    outcome, final, plant_run = fly(pair, request, ChaosConfig(drop=0.05, seed=3))
    assert plant_run.stats.chaos_dropped >= 1
    assert outcome.phase is Phase.failed and outcome.reason.startswith("plant_failed")
    assert final.phase is Phase.failed and final.stats["reason"] == "controller_lost"
    assert [e.kind for e in plant_run.events][:1] == ["watchdog"]
    assert len(outcome.states) < 201  # the states flown before the stall are all there


def test_chaos_options_are_checked():
    for bad in ({"drop": 1.5}, {"drop": -0.1}, {"delay_ms": -1.0}, {"delay_ms": float("nan")}):
        with pytest.raises(ValueError):
            ChaosConfig(**bad)
    done = subprocess.run(
        [sys.executable, "-m", "quadftc.cli", "plant", "--chaos-drop", "2"],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 2 and "chaos drop" in done.stderr
