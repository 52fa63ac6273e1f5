"""A real-time run in a process of its own: the controller and the plant together there, in one
thread (the in-process engine, quadftc.engine.inprocess), and in the service only the rows.

Why: in the service's interpreter the loops of every live run take turns for one GIL, and twenty
real-time runs needed more of it than one core gives (their steps then waited for it, late by
tens of milliseconds). Each run's process has an interpreter of its own, and the plant stays out of
the service's process: a crash in the FMU's native code ends the run's process, the run fails
saying so, the service flies on.

Why no Zenoh between loops and plant there: a session in the run's process would listen on
nothing, so its samples reach no one else, and handing each command and state across it (three
thread wake-ups per step) was most of the process's CPU. The in-process engine flies the same rows
(the reference the Zenoh engine reproduces sample for sample).

Steps are computed ahead, in bursts, and each row held until it is due (see _Child.fly), and the
process asks for a short scheduler slice (quadftc.bus.timeslice), so a row comes out on its tick
whatever its step cost and whatever the service's threads do meanwhile, and the process wakes with
warm caches for most of its work. A fault asked for "now" takes effect at the first step not yet
computed, up to AHEAD_STEPS after the last row out (its event says which); so does one asked for a
time the service has not shown yet but the child has computed (its event says what was asked).

The process is a fork of the plant fork server (its modules already imported). Parent and child
speak over a pipe. Rows go in batches, every SEND_EVERY_S, as raw bytes (a tag, then per row its
lateness and its floats: no pickling, which was a fifth of the child's CPU, and one read for a
batch where a read per row was most of the service's share); the rest are pickled tuples:
  child -> parent: ("plant",) once its FMU is up, ("fault", event, None | reason, the fault as
  flown) answering a fault, ("end", status, error) when the run ended;
  parent -> child: ("fault", FaultSpec, the steps the parent has taken), ("stop",).
The parent keeps the run's record (telemetry, events, the watch, metrics) from the rows as they
come. It alone watches for a lost vehicle, and stops the child when it is: the child flies on for
the few steps the stop takes, rows nobody takes. A child that sends nothing for WATCHDOG_S (an FMU
or a solver that hangs) is killed, and the run fails saying so.
"""

from __future__ import annotations

import collections
import math
import os
import pickle
import select
import shutil
import struct
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from quadftc.bus.embedded import exit_description, fork_server_context, plant_scratch, preload_in_fork_server
from quadftc.bus.timeslice import ask_slice
from quadftc.engine.inprocess import InProcessRun
from quadftc.plant.fmu_factory import FmuFactory
from quadftc.plant.interface import PlantError
from quadftc.sim.core import RunCore, RunStatus, initial_state
from quadftc.sim.faults import at_first_free_step
from quadftc.sim.scenario import FaultSpec, ScenarioSpec
from quadftc.sim.status import RunEnded
from quadftc.sim.telemetry import COLUMNS
from quadftc.types import FloatArray

# the run's process is a fork of a server that has imported this, and built the usual solver
preload_in_fork_server(__name__, "quadftc.engine.run_warm")

CLOSE_S = 5.0  # a stopped child's last words and exit
# The child opens its FMU first, and says so: an FMU not up within START_S hangs (a plant node
# has as long to come up in the Zenoh engine). Building the controller comes next and has no
# bound (it may compile the MPC solver, which takes minutes), but a stop ends the wait.
START_S = 30.0
# Once the child flies: this long without a row or a word from it, it hangs (the plant's own
# watchdog in the Zenoh engine waits as long); added to the wall time of a step.
WATCHDOG_S = 5.0
# The child sends the rows it made at most this long ago, at once. The service takes a real-time
# run's rows in batches anyway (its worker wakes every 50 ms): rows sent a step apart would only
# cost it a read each.
SEND_EVERY_S = 0.04
# The steps computed ahead of the rows out at most: a fault asked for "now" takes effect up to
# this many steps after the last row out.
AHEAD_STEPS = 6
STOP_POLL_S = 0.1  # the longest a stop waits for a sleeping child (steps are 20 ms at speed 1)
_ROWS, _MESSAGE = b"r", b"m"  # the first byte of what the child sends: rows, or a pickled tuple
# after _ROWS, per row: its lateness [s] (NaN: not timed, the first row), then the row's floats
_LATE = struct.Struct("<d")


class _ChildRun(InProcessRun):
    """The child's run: the parent watches the rows (one watch, not two)."""

    def observe(self, row: FloatArray) -> bool:
        return False


class _Child:
    """The child's side: flies the run self-paced, one step per pace_s, and answers the parent."""

    def __init__(self, conn: Any, pace_s: float):
        self.conn, self.pace_s = conn, pace_s
        self.run: _ChildRun | None = None
        self.stop = threading.Event()
        self.send_lock = threading.Lock()  # rows from the flight, answers from the listener
        self.run_lock = threading.Lock()  # the schedule: read by a step, extended by a fault
        self.unsent: list[bytes] = []  # rows made since the last batch (under send_lock)
        self.sent_at = -math.inf

    def send(self, message: tuple) -> None:
        """A message, after the rows made before it (under send_lock: they stay in order)."""
        data = pickle.dumps(message)
        with self.send_lock:
            self._send_rows()
            self.conn.send_bytes(_MESSAGE + data)

    def add_row(self, row: FloatArray, late: float | None, now: float) -> None:
        with self.send_lock:
            self.unsent.append(_LATE.pack(math.nan if late is None else late) + row.tobytes())
            if now - self.sent_at >= SEND_EVERY_S:
                self._send_rows()
                self.sent_at = now

    def _send_rows(self) -> None:
        if self.unsent:
            self.conn.send_bytes(_ROWS + b"".join(self.unsent))
            self.unsent.clear()

    def listen(self) -> None:
        while True:
            try:
                message = self.conn.recv()
            except (EOFError, OSError):  # the service is gone: nobody reads the rows any more
                self.stop.set()
                return
            if message[0] == "stop":
                self.stop.set()
            elif message[0] == "fault":
                self.send(self.fault(message[1], message[2]))

    def fault(self, spec: FaultSpec, seen_k: int) -> tuple:
        """("fault", event, None, the fault as flown) or ("fault", None, reason, None); `seen_k`:
        the steps whose rows the parent had taken when it was asked."""
        assert self.run is not None, "the listener starts once the run is built"
        try:
            with self.run_lock:
                flown = at_first_free_step(spec, seen_k, self.run.k, self.run.dt)
                return ("fault", self.run.add_fault(flown), None, flown)
        except ValueError as exc:
            return ("fault", None, str(exc), None)
        except Exception as exc:  # answered all the same: the parent waits for an answer
            return ("fault", None, f"{type(exc).__name__}: {exc}", None)

    def _sleep_until(self, due: float) -> bool:
        """Sleep until `due` (perf_counter); True if told to stop meanwhile. time.sleep, in slices
        of at most STOP_POLL_S, because a timed Event.wait costs half as much again per wake-up,
        and the run wakes at every step."""
        while (delay := due - time.perf_counter()) > 0:
            if self.stop.is_set():
                return True
            time.sleep(min(delay, STOP_POLL_S))
        return self.stop.is_set()

    def fly(self, run: _ChildRun) -> None:
        """Step k is due k pace_s after the row of step 0 was made; a row's lateness is when it
        came out minus when it was due. Steps are computed ahead and their rows held until they
        are due, so the wait, not the step's work, fills the period (a step with an MPC solve costs
        ten inner ones). They are computed in bursts: once one row is left, up to AHEAD_STEPS, as
        long as one more step fits with half a period to spare before that row is due (a step
        computed ahead may be slowed by the others' on a busy machine). A process that wakes for
        every step pays for it in cold caches (hover, paced: 845 us of CPU a step computed as it
        comes, 500 us in bursts of 5, against 260 us back to back). Between two steps of a burst
        it yields the CPU: on its short slice the scheduler still lets a burst run until its next
        tick or wake-up check, and the rows of other runs due meanwhile waited behind it."""
        ahead: collections.deque[FloatArray] = collections.deque()  # computed, not out yet
        costs: collections.deque[float] = collections.deque(maxlen=AHEAD_STEPS)  # the last steps' [s]
        clock: float | None = None
        refill = True
        while not self.stop.is_set():
            if not ahead and not self._compute(run, ahead, costs):
                return  # flown to its end, every row out
            due = None if clock is None else clock + int(ahead[0][0]) * self.pace_s
            room = refill and len(ahead) < AHEAD_STEPS and not run.done
            if due is not None and room and time.perf_counter() + max(costs) < due - self.pace_s / 2:
                os.sched_yield()  # the burst gives way between its steps to runs whose rows are due
                self._compute(run, ahead, costs)
                refill = len(ahead) < AHEAD_STEPS  # full: no more until one row is left
                continue
            if due is not None and self._sleep_until(due):
                return
            now = time.perf_counter()
            late = None if due is None else now - due
            clock = now if clock is None else clock
            self.add_row(ahead.popleft(), late, now)
            refill = refill or len(ahead) <= 1

    def _compute(self, run: _ChildRun, ahead: collections.deque[FloatArray], costs: collections.deque[float]) -> bool:
        """One more step into `ahead`; False when the run has none left (done, or it failed)."""
        if run.done:
            return False
        t0 = time.perf_counter()
        with self.run_lock:
            row = run.step()
        costs.append(time.perf_counter() - t0)
        if row is None:
            return False
        ahead.append(row)
        return True


def _serve_run(
    conn: Any,
    scratch: str,
    spec: ScenarioSpec,
    fmu_path: str | None,
    mapping: str | None,
    pace_s: float,
    faults: list[FaultSpec],
) -> None:
    """The child: fly `spec` self-paced, one step per pace_s, sending every row; `faults` are those
    added before it started (in order, as the parent scheduled them). Its temporary files (the
    FMU it unpacks) go into `scratch`, which the parent removes once the child has ended, however
    it ended."""
    tempfile.tempdir = scratch
    ask_slice()  # woken on the tick, it takes the CPU from the service's threads' bursts at once
    child = _Child(conn, pace_s)
    status, error = RunStatus.failed.value, None
    try:  # what the parent sends meanwhile waits in the pipe
        plant = FmuFactory(fmu_path, mapping).open(spec.controller_config.dt, initial_state(spec))
        child.send(("plant",))
        run = child.run = _ChildRun(spec, plant=plant)
        for fault in faults:
            run.add_fault(fault)
        threading.Thread(target=child.listen, name="quadftc-run-commands", daemon=True).start()
        child.fly(run)
        status, error = RunStatus(run.status).value, run.error
    except PlantError as exc:  # the FMU would not load or set up
        error = f"the plant could not start: {exc}"
    except Exception as exc:  # reported, never a process that ends without a word
        error = f"{type(exc).__name__}: {exc}"
    finally:
        try:
            child.send(("end", status, error))
        finally:
            conn.close()
            os._exit(0)  # the interpreter's teardown (fmpy, CasADi finalisers) only costs time


class ProcessRun(RunCore):
    """One run flown in a process of its own. Same surface as ZenohRun, self-paced only (it exists
    for real-time runs: a lock-step consumer paces its flight row by row, across a pipe that would
    let the loops run ahead)."""

    def __init__(self, spec: ScenarioSpec, fmu_path: str | Path | None = None, mapping: str | Path | None = None):
        super().__init__(spec)
        self.fmu_path = None if fmu_path is None else str(fmu_path)
        self.mapping = None if mapping is None else str(mapping)
        self.row_late_s: float | None = None
        self._pace_s: float | None = None
        self._queued: list[FaultSpec] = []  # faults added before the child started
        self._process: Any = None
        self._conn: Any = None
        self._scratch: str | None = None
        self._pending: collections.deque[tuple | None] = collections.deque()
        self._k = 0
        self._plant_up = False  # the child said its FMU is up
        self._flying = False  # a row came: from now on the child's silence is watched
        self._ready_poll: Any = None
        self._read_poll: Any = None

    @property
    def k(self) -> int:
        return self._k

    def self_pace(self, step_wall_s: float) -> None:
        if self._process is not None:
            raise RuntimeError("self_pace must be set before the first step")
        if not (math.isfinite(step_wall_s) and step_wall_s > 0):
            raise ValueError(f"step_wall_s must be > 0, got {step_wall_s!r}")
        self._pace_s = step_wall_s

    def ready(self) -> bool:
        """Starts the child if it has not started (so that a consumer that asks first waits for its
        first row here, where a stop can end the wait); True when step() returns without waiting."""
        if self.done or self._pending:
            return True
        if self._process is None:
            self._start()
        return bool(self._ready_poll.poll(0))  # or closed: step() finds out what ended it

    def step(self) -> FloatArray | None:
        if self.done:
            return None
        if self._process is None:
            self._start()
        while True:
            message = self._recv()
            if message is None or message[0] == "end":
                self._conclude(message)
                return None
            if message[0] == "row":
                return self._take(message)

    def add_fault(self, spec: FaultSpec) -> dict[str, Any]:
        if self._process is None:  # the child takes it at its start, at the step computed here
            k = self.schedule.add(spec, now_k=0)
            self._queued.append(spec)
            return self.record_fault(spec, k)
        self._send(("fault", spec, self._k))
        while True:
            messages = self._read()  # the pipe itself: what is pending stays pending, in order
            message = messages[0]
            if len(messages) > 1 or (message is not None and message[0] == "row"):
                self._pending.extend(messages)  # rows that came first: step() takes them in order
                continue
            if message is None or message[0] == "end":
                if message is not None:
                    self._pending.append(message)
                raise RunEnded("the run ended before the fault could be applied")
            _, event, refused, flown = message
            if refused is not None:
                raise ValueError(refused)
            k = int(event["k"])
            self.schedule.add(flown, now_k=k)
            return self.record_fault(flown, k, requested_t=spec.at_s if flown.at_s != spec.at_s else None)

    def stop(self) -> None:
        self._send(("stop",))
        if not self.done:
            self.status = RunStatus.stopped

    def close(self) -> None:
        process = self._process
        if process is None:
            return
        self._send(("stop",))
        deadline = time.monotonic() + CLOSE_S
        while process.is_alive() and time.monotonic() < deadline:  # drain: a child blocked on a full pipe ends
            try:
                if self._conn.poll(0.05) and (self._recv() or ("end",))[0] == "end":
                    break
            except (EOFError, OSError):
                break
        process.join(CLOSE_S)
        if process.is_alive():
            process.kill()
            process.join()
        self._conn.close()
        if self._scratch is not None:
            shutil.rmtree(self._scratch, ignore_errors=True)

    # -- the pipe --------------------------------------------------------------------------
    def _start(self) -> None:
        if self._pace_s is None:
            raise RuntimeError("a run in its own process flies in real time: call self_pace first")
        ctx = fork_server_context()
        self._conn, child_end = ctx.Pipe(duplex=True)
        # the child's temporary folder, as a plant process has (quadftc.bus.embedded): a run whose
        # process was killed leaves no unpacked copy of its FMU behind
        self._scratch = plant_scratch()
        args = (child_end, self._scratch, self.spec, self.fmu_path, self.mapping, self._pace_s, self._queued)
        self._process = ctx.Process(target=_serve_run, args=args, name=f"quadftc-run-{self.spec.name}", daemon=True)
        self._process.start()
        child_end.close()
        # Connection.poll builds a selector per call; a poll object may not be polled by two
        # threads at once: ready() has one (the worker's, outside the run's lock), the reads
        # another (under it: step() and add_fault() take turns)
        self._ready_poll, self._read_poll = select.poll(), select.poll()
        for poller in (self._ready_poll, self._read_poll):
            poller.register(self._conn.fileno(), select.POLLIN)
        self.status = RunStatus.running

    def _send(self, message: tuple) -> None:
        if self._conn is None:
            return
        try:
            self._conn.send(message)
        except (EOFError, OSError):  # it ended: what it said last is still in the pipe
            pass

    def _recv(self) -> tuple | None:
        """The next message: one read ahead (a batch's next row, what add_fault read), else the
        pipe's; None once it closed."""
        if not self._pending:
            self._pending.extend(self._read())
        return self._pending.popleft()

    def _read(self) -> list[tuple | None]:
        """What the child sent next: its rows ("row", row, late) in order, or one message; [None]
        once the pipe closed."""
        while True:
            try:
                data = self._next_bytes()
            except (EOFError, OSError):
                return [None]
            if data is None:
                return [self._hung()]
            if data[:1] == _ROWS:
                self._flying = True
                batch = np.frombuffer(data, dtype=float, offset=1).reshape(-1, 1 + len(COLUMNS)).copy()
                return [("row", record[1:], None if math.isnan(record[0]) else float(record[0])) for record in batch]
            message: tuple = pickle.loads(data[1:])  # from our own child, over its private pipe
            if message != ("plant",):
                return [message]
            self._plant_up = True  # said once, before any row: read on

    def _next_bytes(self) -> bytes | None:
        """The child's next message as sent; None when it said nothing for as long as its watchdog
        allows at this stage."""
        if self._flying:
            limit_s: float | None = WATCHDOG_S + (self._pace_s or 0.0)
        else:
            limit_s = None if self._plant_up else START_S
        if limit_s is not None and not self._read_poll.poll(limit_s * 1e3):
            return None
        data: bytes = self._conn.recv_bytes()
        return data

    def _hung(self) -> tuple:
        """The child said nothing for the watchdog's time: it is stopped, the run fails saying why."""
        self._process.kill()
        self._process.join(CLOSE_S)
        if self._flying:
            reason = f"the run's process sent nothing for {WATCHDOG_S:g} s (the FMU or the solver hung): it was stopped"
        else:
            reason = f"the plant did not come up within {START_S:g} s: its process was stopped"
        return ("end", RunStatus.failed.value, reason)

    def _take(self, message: tuple) -> FloatArray:
        row: FloatArray = message[1]
        self.row_late_s = message[2]
        self.telemetry.append(row)
        self._k = int(row[0]) + 1
        if self.observe(row):  # lost at this row: the child does not watch, it is told to stop
            self._send(("stop",))
        return row

    def _conclude(self, message: tuple | None) -> None:
        if self.status in (RunStatus.stopped, RunStatus.lost):
            return
        if message is None:  # the pipe closed without a last word: the process was ended
            self.fail(f"the plant process ended while the run flew ({self._ending()})")
            return
        _, status, error = message
        if status == RunStatus.finished.value and self._k >= self.n_steps:
            self.status = RunStatus.finished
        elif status == RunStatus.lost.value:  # lost on a state that made no row (not finite)
            self.lose(self._k, error or f"lost at {self._k * self.dt:.2f} s")
        else:
            self.fail(error or f"ended at step {self._k} of {self.n_steps}")

    def _ending(self) -> str:
        self._process.join(1.0)  # its pipe closed as it ended: reap it for its exit code
        return exit_description(self._process.exitcode)
