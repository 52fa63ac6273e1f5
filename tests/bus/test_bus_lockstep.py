"""The lock-step protocol with the plant node and the controller in two threads of this process,
each on its own Zenoh session (TCP loopback). The reference is the in-process loop."""

from __future__ import annotations

import contextlib
import threading
import time

import numpy as np
import pytest
from tests.bus.bus_helpers import assert_same_flight
from tests.bus.toy import (
    N_DEFAULT,
    ToyController,
    fly_inprocess,
    paper_like_faults,
    reference_quadrotor,
    toy_factory,
)

from quadftc.bus import codec, keys
from quadftc.bus.codec import Reject
from quadftc.bus.ctrl_node import ControllerRun, OuterNode, request_run, wait_for_plant
from quadftc.bus.lockstep import PlantUnavailable
from quadftc.bus.messages import (
    FaultCommand,
    Phase,
    RotorCommand,
    RunRequest,
    SafetyPolicy,
)
from quadftc.bus.plant_node import PlantNode
from quadftc.bus.session import BusConfig, loopback_endpoint, open_session, wait_matching
from quadftc.params import QuadrotorParams
from quadftc.plant.allocation import equivalent_faults
from quadftc.plant.interface import Faults, InitialState

INITIAL = InitialState(p=np.array([0.2, -0.1, 0.0]), q=np.array([0.01, 0.0, 0.0]))
# absolute fault inputs: the paper's fault plus 10 % loss on rotor 2
ROTOR2_LOSS = FaultCommand(
    at_k=1200,
    faults=Faults(
        effectiveness=np.array([1.0, 0.9, 1.0, 1.0]),
        bias=np.array([1.0, 0, 0, 1.0]),
        sigma_T=0.9,
        sigma_tau=np.full(3, 0.9),
    ),
)


@contextlib.contextmanager
def plant_node(session, name="toy", factory=toy_factory, **kw):
    node = PlantNode(session, name, factory, **kw).start()
    try:
        yield node
    finally:
        node.close()


def fly(session, request, plant="toy", controller=None, **kw):
    ctl = controller or ToyController(dt=request.dt)
    run = ControllerRun(session, request, ctl.inner, N_DEFAULT, outer=kw.pop("outer", ctl.outer), plant=plant, **kw)
    try:
        run.start(timeout=5.0)
        outcome = run.run()
        if outcome.phase is Phase.done:  # the plant's run is over too: the node takes the next request
            run.wait_plant_final(2.0)
        return outcome
    finally:
        run.close()


def reference(request, faults_at=None):
    ctl = ToyController(dt=request.dt)
    plant = reference_quadrotor(request.dt, request.initial)
    return fly_inprocess(
        plant, ctl.outer, ctl.inner, N_DEFAULT, request.n_steps, faults_at=faults_at, schedule=request.faults
    )


def test_two_threads_reproduce_the_inprocess_loop_bit_for_bit(pair):
    a, b = pair
    request = RunRequest(run_id="bitwise", dt=0.02, n_steps=1500, initial=INITIAL, faults=(ROTOR2_LOSS,))
    faults_at = paper_like_faults(750)
    with plant_node(a) as node:
        assert wait_for_plant(b, "toy", 5.0)
        outcome = fly(b, request, faults_at=faults_at)
        assert node.wait_finished(1, 5.0)
    ref = reference(request, faults_at)
    assert outcome.phase is Phase.done and outcome.reason == "" and outcome.rejects == {}
    assert_same_flight(outcome.states, ref.states)
    assert [c.rotors.tobytes() for c in outcome.commands] == [c.rotors.tobytes() for c in ref.commands]
    assert [o.u_T for o in outcome.outers] == [o.u_T for o in ref.outers] and len(outcome.outers) == 300
    run = node.finished[0]
    assert run.phase is Phase.done and run.stats.faults_applied >= 6 and run.rejects.total == 0
    # The plant reports the equivalent sigma of eq. (5), as the FMU does: at k = 1300 the rotor-2 loss
    # scales sigma_T = 0.9 by the mean rotor effectiveness, so the expected value is computed, not 0.9.
    in_force = equivalent_faults(ROTOR2_LOSS.faults, QuadrotorParams().allocation)
    assert outcome.states[-1].k == 1500 and outcome.states[700].sigma_T == 1.0
    assert outcome.states[1300].sigma_T == in_force.sigma[0]


@pytest.mark.realtime
def test_pacing_does_not_change_the_flight(pair):
    a, b = pair
    flights, walls = {}, {}
    with plant_node(a) as node:
        assert wait_for_plant(b, "toy", 5.0)
        for i, speed in enumerate((None, 5.0, 1.0)):
            request = RunRequest(run_id=f"pace{i}", dt=0.02, n_steps=25, initial=INITIAL, speed=speed)
            t0 = time.monotonic()
            outcome = fly(b, request)
            walls[speed] = time.monotonic() - t0
            assert outcome.phase is Phase.done
            flights[speed] = outcome.states
        assert node.wait_finished(3, 5.0)
    assert_same_flight(flights[None], flights[5.0])
    assert_same_flight(flights[None], flights[1.0])
    assert walls[1.0] >= 25 * 0.02 and walls[5.0] >= 25 * 0.02 / 5  # the plant really kept the pace
    jitter = node.finished[2].stats.jitter.report(whole=True)
    assert jitter["n"] == 25


def _paced_wait_cpu_s(a, b, spin_s: float, run_id: str) -> tuple[float, dict]:
    """CPU seconds the plant node's own thread spent outside the plant's steps (waiting, receiving,
    publishing) over one paced 1 s run, and its publish lateness. The steps' share is the CPU time
    of the same 50 steps flown here: their wall times would count the time a loaded machine
    descheduled the thread, which made the difference negative."""
    request = RunRequest(run_id=run_id, dt=0.02, n_steps=50, initial=INITIAL, speed=1.0)
    with plant_node(a, spin_s=spin_s) as node:
        assert wait_for_plant(b, "toy", 5.0)
        assert node._thread is not None and node._thread.ident is not None
        clock = time.pthread_getcpuclockid(node._thread.ident)
        cpu0 = time.clock_gettime(clock)
        outcome = fly(b, request)
        assert outcome.phase is Phase.done
        assert node.wait_finished(1, 5.0)
        cpu = time.clock_gettime(clock) - cpu0
    return cpu - _steps_cpu_s(request, outcome.commands), node.finished[0].stats.jitter.report(whole=True)


def _steps_cpu_s(request: RunRequest, commands) -> float:
    """CPU seconds of the toy plant's steps on these commands, on this thread."""
    toy = toy_factory(request)
    t0 = time.thread_time()
    for command in commands:
        toy.step(np.asarray(command.rotors, dtype=float))
    return time.thread_time() - t0


@pytest.mark.realtime
def test_a_paced_plant_sleeps_to_its_due_time_instead_of_spinning(pair):
    a, b = pair
    sleep_cpu, late = _paced_wait_cpu_s(a, b, 0.0, "sleeps")
    spin_cpu, _ = _paced_wait_cpu_s(a, b, 0.002, "spins")  # the old busy wait, as the measure's check
    assert late["n"] == 50 and late["min_us"] >= 0.0  # never published before it was due
    # Besides the toy's steps, the node's thread receives a command and publishes a state per step
    # (31-37 ms of CPU in the 1 s run, measured on a quiet machine); the busy wait adds up to 2 ms of
    # every 20 ms step (100 ms; 65-90 ms more measured), less only while the machine's load takes
    # its core away. The bound of 60 ms (6 %) leaves room for a slower machine and still fails a spin.
    assert sleep_cpu < 0.06, (sleep_cpu, spin_cpu)
    assert spin_cpu > sleep_cpu, (sleep_cpu, spin_cpu)
    # A timed sleep wakes within the kernel's timer slack (~50 us) on an idle core; here the node
    # shares the interpreter with the controller (one GIL), and the bound of 2 ms leaves room for
    # that and for a machine shared with other work.
    assert late["median_us"] < 2000.0, late


def test_a_separate_outer_node_gives_the_same_flight(pair):
    a, b = pair
    request = RunRequest(run_id="split", dt=0.02, n_steps=300, initial=INITIAL)
    ctl = ToyController()
    outer_node = OuterNode(b, request.run_id, request.n_steps, ctl.outer, N_DEFAULT, plant="toy")
    result = {}
    thread = threading.Thread(target=lambda: result.update(outer=outer_node.run()))
    with plant_node(a):
        assert wait_for_plant(b, "toy", 5.0)
        thread.start()
        outcome = fly(b, request, controller=ctl, outer=None)
        thread.join(5.0)
    outer_node.close()
    assert result["outer"] == (Phase.done, "") and outer_node.published == 60
    assert outcome.phase is Phase.done
    assert_same_flight(outcome.states, reference(request).states)


@pytest.mark.realtime
def test_malformed_samples_from_a_third_session_are_counted_not_fatal(pair, endpoint):
    a, b = pair
    request = RunRequest(run_id="evil", dt=0.02, n_steps=30, initial=INITIAL, speed=1.0)  # 20 ms a step: room to inject
    # The injector links to both others itself: relying on the peers' gossip to complete the mesh
    # left it unreachable from the controller within 5 s on a loaded machine (seen in CI).
    b.close()  # replaced by a controller session on a known endpoint
    b_listen = loopback_endpoint()
    with (
        open_session(BusConfig(listen=(b_listen,), connect=(endpoint,))) as b,
        open_session(BusConfig(connect=(endpoint, b_listen))) as evil,
        plant_node(a) as node,
    ):
        assert wait_for_plant(b, "toy", 5.0)
        cmd_pub = evil.declare_publisher(keys.cmd(request.run_id))
        state_pub = evil.declare_publisher(keys.state(request.run_id))
        fault_pub = evil.declare_publisher(keys.fault(request.run_id))
        injected = threading.Event()

        def inject(sample):  # on the first command seen for k = 10: replay it, then the garbage
            cmd = codec.decode_command(sample.payload.to_bytes())
            if cmd.k != 10 or injected.is_set():
                return
            good = codec.encode_command(cmd)
            cmd_pub.put(good)  # duplicate of k = 10
            cmd_pub.put(codec.encode_command(RotorCommand(k=3, t=0.06, rotors=cmd.rotors)))  # out of order
            cmd_pub.put(codec.encode_command(RotorCommand(k=500, t=10.0, rotors=cmd.rotors)))  # from the future
            cmd_pub.put(good[:-8])  # wrong size
            cmd_pub.put(b"JUNK" + good[4:])  # wrong magic
            cmd_pub.put(good[:5] + b"\x07" + good[6:])  # wrong version
            cmd_pub.put(good[:24] + np.array([np.nan, 1, 1, 1]).tobytes())  # NaN thrust
            state_pub.put(b"\x00" * 224)  # garbage state
            state_pub.put(codec.encode_command(cmd))  # a command where a state belongs
            fault_pub.put(b'{"schema": "quadftc.fault", "version": 1, "at_k": 12, "faults": {"sigma_T": NaN}}')
            injected.set()

        spy = evil.declare_subscriber(keys.cmd(request.run_id), inject)
        assert wait_matching(cmd_pub, 5.0)
        # the controller's session must know the spy before k = 10's command goes out (0.2 s in):
        # on a loaded machine the declaration can take longer than that to reach it
        probe = b.declare_publisher(keys.cmd(request.run_id))
        assert wait_matching(probe, 5.0)  # no plant subscribed yet: the match is the spy
        probe.undeclare()
        outcome = fly(b, request)
        assert injected.wait(5.0) and node.wait_finished(1, 5.0)
        spy.undeclare()
    assert outcome.phase is Phase.done
    assert_same_flight(outcome.states, reference(request).states)
    plant_rejects = node.finished[0].rejects.as_dict()
    assert plant_rejects == {
        "bad_magic": 1,
        "bad_size": 1,
        "bad_version": 1,
        "duplicate": 1,
        "future": 1,
        "non_finite": 2,
        "out_of_order": 1,
    }
    assert outcome.rejects == {"bad_magic": 1, "bad_schema": 1}
    final = outcome.plant_status or node.finished[0]
    assert final is not None


@pytest.mark.realtime
def test_realtime_mode_holds_the_last_command_when_one_is_late(pair):
    a, b = pair
    request = RunRequest(run_id="rt", dt=0.02, n_steps=30, initial=INITIAL, speed=1.0, realtime=True, status_every=10)
    ctl = ToyController()

    def slow_inner(k, q, omega, outer):
        if k == 10:
            time.sleep(0.05)  # a computation that overruns its step by 2.5 periods
        return ctl.inner(k, q, omega, outer)

    with plant_node(a) as node:
        assert wait_for_plant(b, "toy", 5.0)
        run = ControllerRun(b, request, slow_inner, N_DEFAULT, outer=ctl.outer, plant="toy")
        try:
            run.start(5.0)
            outcome = run.run()
            final = run.wait_plant_final(5.0)
        finally:
            run.close()
        assert node.wait_finished(1, 5.0)
    stats = node.finished[0].stats
    assert outcome.phase is Phase.done and final is not None and final.phase is Phase.done
    # at least steps 10 and 11 are flown on held commands (more if this box stalls us: that is what
    # the real-time mode is there to show); every step is either on time or held
    assert stats.held_steps >= 2 and stats.late_arrivals >= 1
    assert final.stats["held_steps"] == stats.held_steps and final.stats["delay"]["n"] == 30 - stats.held_steps
    assert final.stats["jitter"]["n"] == 30
    ref = reference(request).states
    assert outcome.states[-1].v.tobytes() != ref[-1].v.tobytes()  # the holds changed the flight, as they must


def test_watchdog_stop_policy_ends_the_run_and_the_controller_hears_it(pair):
    a, b = pair
    request = RunRequest(run_id="dog", dt=0.02, n_steps=100, watchdog_s=0.2, safety=SafetyPolicy.stop)
    ctl = ToyController()
    release = threading.Event()

    def hanging_inner(k, q, omega, outer):
        if k == 10:
            release.wait(5.0)  # the controller hangs
        return ctl.inner(k, q, omega, outer)

    with plant_node(a) as node:
        assert wait_for_plant(b, "toy", 5.0)
        run = ControllerRun(b, request, hanging_inner, N_DEFAULT, outer=ctl.outer, plant="toy")
        result = {}
        thread = threading.Thread(target=lambda: result.update(outcome=run.run()))
        run.start(5.0)
        thread.start()
        assert node.wait_finished(1, 5.0)
        release.set()
        thread.join(5.0)
        run.close()
    plant_run = node.finished[0]
    assert plant_run.phase is Phase.failed and plant_run.reason == "controller_lost"
    assert [e.kind for e in plant_run.events] == ["watchdog", "run_failed"] and plant_run.events[0].k == 10
    outcome = result["outcome"]
    assert outcome.phase is Phase.failed and outcome.reason.startswith("plant_failed: controller_lost: no command for")
    assert len(outcome.states) == 11  # telemetry up to the loss is kept


@pytest.mark.realtime
def test_watchdog_hover_then_the_controller_takes_control_back(pair):
    a, b = pair
    request = RunRequest(run_id="hover", dt=0.02, n_steps=40, speed=1.0, watchdog_s=0.1, safety=SafetyPolicy.hover)
    ctl = ToyController()

    def pausing_inner(k, q, omega, outer):
        if k == 10:
            time.sleep(0.25)  # a long stall: the watchdog trips, the plant hovers meanwhile
        return ctl.inner(k, q, omega, outer)

    with plant_node(a) as node:
        assert wait_for_plant(b, "toy", 5.0)
        run = ControllerRun(b, request, pausing_inner, N_DEFAULT, outer=ctl.outer, plant="toy")
        try:
            run.start(5.0)
            outcome = run.run()
        finally:
            run.close()
        assert node.wait_finished(1, 5.0)
    plant_run = node.finished[0]
    kinds = [e.kind for e in plant_run.events]
    assert plant_run.phase is Phase.done and kinds[:2] == ["watchdog", "watchdog_recovered"] and kinds[-1] == "run_done"
    assert plant_run.events[0].detail["policy"] == "hover"
    assert 3 <= plant_run.stats.safety_steps <= 15
    assert plant_run.rejects[Reject.out_of_order] >= 1  # the commands of the steps flown on hover came too late
    assert outcome.phase is Phase.done


def test_run_requests_that_cannot_be_served_are_refused_with_a_reason(pair):
    a, b = pair

    def broken_factory(request):
        raise RuntimeError("no such FMU")

    with plant_node(a, name="broken", factory=broken_factory):
        assert wait_for_plant(b, "broken", 5.0)
        with pytest.raises(PlantUnavailable, match="plant_error: RuntimeError: no such FMU"):
            request_run(b, "broken", RunRequest(run_id="x", dt=0.02, n_steps=5), timeout=5.0)
        replies = list(b.get(keys.plant_start("broken"), payload=b"{garbage", timeout=5.0))
        assert len(replies) == 1 and "bad_request" in codec.decode_run_reply(replies[0].err.payload.to_bytes()).reason
    with pytest.raises(PlantUnavailable, match="no plant 'nobody'"):
        request_run(b, "nobody", RunRequest(run_id="x", dt=0.02, n_steps=5), timeout=1.0)
    with plant_node(a, name="busy") as node:
        assert wait_for_plant(b, "busy", 5.0)
        slow = RunRequest(run_id="long", dt=0.02, n_steps=10_000, watchdog_s=30.0)
        listener = b.declare_subscriber(keys.state("long"), lambda s: None)  # so the plant starts flying
        request_run(b, "busy", slow, timeout=5.0)
        with pytest.raises(PlantUnavailable, match="busy"):
            request_run(b, "busy", RunRequest(run_id="second", dt=0.02, n_steps=5), timeout=5.0)
        node.stop()  # ends the idle run (nobody sends commands) as stopped
        listener.undeclare()
    assert node.finished[0].reason == "stopped"
