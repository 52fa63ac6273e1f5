"""A real-time run in a process of its own (quadftc.engine.run_process): the real fork-server
child flying the built-in FMU, the rows over the pipe."""

from __future__ import annotations

import os
import signal
import threading
import time

import numpy as np
import pytest

from quadftc.engine import run_process
from quadftc.engine.inprocess import InProcessRun
from quadftc.engine.run_process import WATCHDOG_S, ProcessRun
from quadftc.sim.core import RunStatus
from quadftc.sim.presets import preset
from quadftc.sim.scenario import RotorLoE, WrenchFault
from quadftc.sim.status import RunEnded
from quadftc.sim.telemetry import INDEX

pytestmark = pytest.mark.realtime
STEP_S = 0.02  # speed 1: the paper's inner step of wall time per step


def hover(duration_s: float):
    return preset("hover").model_copy(update={"duration_s": duration_s})


def fly(run: ProcessRun) -> None:
    while run.step() is not None:
        pass
    run.close()


def test_it_flies_the_in_process_rows_and_times_them():
    spec = hover(1.0)
    run = ProcessRun(spec)
    run.self_pace(STEP_S)
    t0 = time.perf_counter()
    fly(run)
    wall = time.perf_counter() - t0
    ref = InProcessRun(spec).run()
    assert run.status is RunStatus.finished and run.error is None
    got, want = run.telemetry.data, ref.telemetry.data
    timing = INDEX["mpc_solve_ms"]  # a wall time, the one column that differs between two flights
    assert got.shape == want.shape == (50, len(INDEX))
    assert np.array_equal(np.delete(got, timing, axis=1), np.delete(want, timing, axis=1))
    # paced: 50 steps of 20 ms take a second; starting the child and its plant takes more
    assert wall >= 0.98, wall
    assert run.row_late_s is not None and run.row_late_s < 0.5  # the child timed its rows


def test_faults_are_answered_with_rows_waiting_and_keep_their_order():
    run = ProcessRun(hover(3.0))
    run.self_pace(STEP_S)
    for _ in range(30):
        run.step()
    time.sleep(0.3)  # rows pile up in the pipe while nobody takes them (once, this hung add_fault)
    with pytest.raises(ValueError, match="in the past"):
        run.add_fault(RotorLoE(kind="rotor_loe", rotor=1, effectiveness=0.9, at_s=0.0))
    event = run.add_fault(RotorLoE(kind="rotor_loe", rotor=1, effectiveness=0.9))
    assert event["k"] >= 30  # "now" is the child's next step, at or past what was taken here
    fly(run)
    ks = run.telemetry.data[: run.telemetry.n, INDEX["k"]]
    assert np.array_equal(ks, np.arange(len(ks))) and len(ks) == 150  # none lost, none twice
    assert [e["k"] for e in run.events if e["kind"] == "rotor_loe"] == [event["k"]]
    assert run.status is RunStatus.finished


def test_a_fault_asked_for_a_step_computed_but_not_shown_takes_effect_at_the_first_one_not_computed():
    """What the service shows is what the parent took; the child has flown on (rows in the pipe,
    steps computed ahead). A fault at a step shown is in the past; one after them but already
    computed cannot change what was computed, so it takes effect at the first step that was not,
    and its event says what was asked; one not computed yet takes effect as asked."""
    run = ProcessRun(hover(3.0))
    run.self_pace(STEP_S)
    for _ in range(30):
        run.step()
    time.sleep(0.3)  # 15 more steps' rows out, and some computed ahead, none of them taken
    with pytest.raises(ValueError, match=r"in the past \(the run is at 0\.600 s\)"):
        run.add_fault(WrenchFault(kind="wrench", sigma_T=0.95, at_s=29 * STEP_S))
    moved = run.add_fault(WrenchFault(kind="wrench", sigma_T=0.95, at_s=30 * STEP_S))
    as_asked = run.add_fault(RotorLoE(kind="rotor_loe", rotor=1, effectiveness=0.97, at_s=2.0))
    # 0.3 s of flight after the 30 taken: the child was well past step 30 (10 steps of slack for
    # a slow start of its rows)
    assert moved["k"] > 35 and moved["t"] == pytest.approx(moved["k"] * STEP_S, abs=1e-12)
    assert moved["requested_t"] == 30 * STEP_S
    assert as_asked["k"] == 100 and "requested_t" not in as_asked
    fly(run)
    assert run.status is RunStatus.finished  # mild faults: the hover at 0.5 m stays off the ground
    # the flight is the one with the faults where the events say, exactly
    ref = InProcessRun(hover(3.0))
    ref.add_fault(WrenchFault(kind="wrench", sigma_T=0.95, at_s=moved["t"]))
    ref.add_fault(RotorLoE(kind="rotor_loe", rotor=1, effectiveness=0.97, at_s=2.0))
    ref.run()
    timing = INDEX["mpc_solve_ms"]
    got, want = run.telemetry.data[: run.telemetry.n], ref.telemetry.data[: ref.telemetry.n]
    assert np.array_equal(np.delete(got, timing, axis=1), np.delete(want, timing, axis=1))


def test_ready_may_be_asked_while_a_fault_is_added():
    """The service's worker asks ready() outside the run's lock while a request adds a fault
    under it (once, the two polled one poll object at once: RuntimeError, a 500)."""
    run = ProcessRun(hover(3.0))
    run.self_pace(STEP_S)
    run.step()
    errors: list[BaseException] = []
    done = threading.Event()

    def ask() -> None:
        try:
            while not done.is_set():
                run.ready()
        except BaseException as exc:  # what the worker thread would have died of
            errors.append(exc)

    asker = threading.Thread(target=ask)
    asker.start()
    try:
        events = [run.add_fault(RotorLoE(kind="rotor_loe", rotor=1 + i % 4, effectiveness=0.99)) for i in range(40)]
    finally:
        done.set()
        asker.join()
    assert not errors, errors
    assert [e["k"] for e in events] == sorted(e["k"] for e in events)
    fly(run)
    assert run.status is RunStatus.finished


def test_a_fault_that_comes_as_the_run_ends_says_the_run_ended():
    run = ProcessRun(hover(0.3))
    run.self_pace(STEP_S)
    run.step()
    run._process.join(10.0)  # it flew its 15 steps and ended; its rows and last word wait in the pipe
    with pytest.raises(RunEnded, match="the run ended before the fault could be applied"):
        run.add_fault(RotorLoE(kind="rotor_loe", rotor=1, effectiveness=0.9))
    fly(run)  # the rows read past on the way are still taken, in order
    assert run.status is RunStatus.finished and run.telemetry.n == 15


def test_a_killed_run_process_fails_the_run_saying_so():
    run = ProcessRun(hover(60.0))
    run.self_pace(STEP_S)
    for _ in range(10):
        run.step()
    os.kill(run._process.pid, signal.SIGKILL)  # as a crash in the FMU's native code would
    t0 = time.monotonic()
    fly(run)
    assert time.monotonic() - t0 < 5.0  # the pipe closes with the process: no timeout to wait for
    assert run.status is RunStatus.failed
    assert run.error == "the plant process ended while the run flew (killed by SIGKILL)"
    assert 10 <= run.telemetry.n < 3000  # what came before it stays


def test_a_run_process_that_hangs_is_stopped_and_the_run_fails_saying_so():
    run = ProcessRun(hover(60.0))
    run.self_pace(STEP_S)
    for _ in range(10):
        run.step()
    pid = run._process.pid
    os.kill(pid, signal.SIGSTOP)  # as an FMU or a solver that never returns: alive, and silent
    t0 = time.monotonic()
    fly(run)
    waited = time.monotonic() - t0
    assert WATCHDOG_S <= waited < WATCHDOG_S + 3.0, waited  # its watchdog, then no longer than a kill takes
    assert run.status is RunStatus.failed
    assert run.error == "the run's process sent nothing for 5 s (the FMU or the solver hung): it was stopped"
    assert not run._process.is_alive()
    assert 10 <= run.telemetry.n < 3000  # what came before it stays


def test_a_plant_that_does_not_come_up_is_stopped_and_the_run_fails_saying_so(monkeypatch):
    monkeypatch.setattr(run_process, "START_S", 1.0)  # the parent's bound: the child knows none
    for _ in range(5):  # stop the child before it has said its FMU is up (it takes it ~40 ms)
        run = ProcessRun(hover(60.0))
        run.self_pace(STEP_S)
        assert not run.ready()  # ready() starts the child: a consumer waits there, where a stop can end it
        os.kill(run._process.pid, signal.SIGSTOP)  # as an FMU whose instantiation never returns
        if not run._read_poll.poll(100):  # it said nothing yet: the start is what hangs
            break
        os.kill(run._process.pid, signal.SIGKILL)  # it was quicker than the stop: again
        run.close()
    else:
        pytest.fail("the child said its FMU was up before it could be stopped, five times")
    t0 = time.monotonic()
    assert run.step() is None
    assert time.monotonic() - t0 < 1.0 + 3.0  # its bound, then no longer than a kill takes
    assert run.status is RunStatus.failed
    assert run.error == "the plant did not come up within 1 s: its process was stopped"
    assert not run._process.is_alive() and run.telemetry.n == 0
    run.close()


def test_the_fork_server_warm_up_finds_compiled_solvers_without_compiling(tmp_path, monkeypatch):
    """run_warm builds only what the cache holds: is_compiled tells without compiling anything."""
    import casadi as ca

    from quadftc import codegen

    monkeypatch.setenv("QUADFTC_CACHE", str(tmp_path))  # an empty cache of its own
    x = ca.SX.sym("x")
    fn = ca.Function("quadftc_warm_probe", [x], [x * x + 1])
    assert not codegen.is_compiled(fn)
    assert not list(tmp_path.rglob("*.so"))  # asking compiled nothing
    compiled, info = codegen.compile_function(fn)
    assert info.compiled and codegen.is_compiled(fn)
    assert float(compiled(3.0)) == 10.0
    other = ca.Function("quadftc_warm_probe", [x], [x * x + 2])  # same name, other code
    assert not codegen.is_compiled(other)


class _SlowPlant:
    """The real FMU, each step taking SLOW_S more: as a step with a long solve would."""

    SLOW_S = 0.008

    def __init__(self, plant):
        self._plant = plant

    def step(self, rotors):
        time.sleep(self.SLOW_S)
        return self._plant.step(rotors)

    def __getattr__(self, name):
        return getattr(self._plant, name)


def test_a_step_is_computed_ahead_and_its_row_comes_when_it_is_due():
    """Rows are held to their due time, not made then: a step that costs 8 ms of a 20 ms period
    makes no row late (made at its due time, every row would be at least 8 ms late)."""
    from multiprocessing import Pipe

    from quadftc.plant.fmu_factory import FmuFactory
    from quadftc.sim.core import initial_state

    spec = hover(0.5)
    plant = _SlowPlant(FmuFactory(None, None).open(spec.controller_config.dt, initial_state(spec)))
    ours, theirs = Pipe(duplex=True)
    child = run_process._Child(theirs, STEP_S)
    child.fly(run_process._ChildRun(spec, plant=plant))
    child.send(("end",))  # after the rows not sent yet, as the child's last word
    late = []
    while (data := ours.recv_bytes())[:1] == run_process._ROWS:
        late.extend(np.frombuffer(data, offset=1).reshape(-1, 1 + len(INDEX))[:, 0])
    plant.close()
    assert len(late) == 25 and np.isnan(late[0])  # the first row starts the clock
    # 4 ms: half the step's cost, and many times what a wake-up takes even on a loaded machine
    assert np.median(late[1:]) < _SlowPlant.SLOW_S / 2, late


def test_the_run_process_asks_for_a_short_slice():
    """It wakes on the tick beside the service's threads (see quadftc.bus.timeslice): where the
    kernel reports slices (Linux 6.12 on), the child's is the short one it asked for."""
    from quadftc.bus.timeslice import MIN_SLICE_NS

    run = ProcessRun(hover(2.0))
    run.self_pace(STEP_S)
    run.step()
    with open(f"/proc/{run._process.pid}/sched") as f:
        slices = [line.split(":")[1].strip() for line in f if line.startswith("se.slice")]
    run.stop()
    fly(run)
    if not slices:
        pytest.skip("this kernel reports no slice (before 6.6): nothing to ask for")
    assert slices == [str(MIN_SLICE_NS)]


def test_steps_are_computed_in_bursts_and_never_more_than_ahead_steps_ahead():
    """Up to AHEAD_STEPS computed ahead of the rows out (a fault "now" waits no longer than that),
    and more than one at times: the bursts that spare the process a cold wake per step."""
    from multiprocessing import Pipe

    from quadftc.plant.fmu_factory import FmuFactory
    from quadftc.sim.core import initial_state

    spec = hover(1.0)
    plant = FmuFactory(None, None).open(spec.controller_config.dt, initial_state(spec))
    run = run_process._ChildRun(spec, plant=plant)
    _ours, theirs = Pipe(duplex=True)  # kept open: the child's batches wait in it
    child = run_process._Child(theirs, STEP_S)
    leads = []
    add_row = child.add_row

    def counted(row, late, now):
        leads.append(run.k - (int(row[0]) + 1))  # steps computed beyond the row now out
        add_row(row, late, now)

    child.add_row = counted
    child.fly(run)
    plant.close()
    assert len(leads) == 50 and run.status is RunStatus.finished
    assert max(leads) <= run_process.AHEAD_STEPS - 1 and max(leads) >= 2, leads
