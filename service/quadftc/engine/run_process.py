"""A real-time run in a process of its own: the controller's loops and the plant node together
there, on one Zenoh session (quadftc.bus.embedded: the plant in a thread, each sample handed over
inside the session), and in the service only the rows.

Why: in the service's interpreter the loops of every live run take turns for one GIL, and twenty
real-time runs needed more of it than one core gives (their steps then waited for it, late by
tens of milliseconds). Each run's process has an interpreter of its own, and the plant stays out of
the service's process: a crash in the FMU's native code ends the run's process, the run fails
saying so, the service flies on.

The process is a fork of the plant fork server (its modules already imported). Parent and child
speak over a pipe. Each step's row goes as raw bytes (a tag, its lateness, the row's floats: no
pickling, which was a fifth of the child's CPU); the rest are pickled tuples:
  child -> parent: ("fault", event, None | reason) answering a fault, ("end", status, error) when
  the run ended;
  parent -> child: ("fault", FaultSpec), ("stop",).
The parent keeps the run's record (telemetry, events, the watch, metrics) from the rows as they
come. It alone watches for a lost vehicle, and stops the child when it is: the child's loops fly
on for the few steps the stop takes, rows nobody takes.
"""

from __future__ import annotations

import collections
import math
import os
import pickle
import shutil
import struct
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from quadftc.bus.embedded import exit_description, fork_server_context, plant_scratch, preload_in_fork_server
from quadftc.engine.zenoh import ZenohOptions, ZenohRun
from quadftc.sim.core import RunCore, RunStatus
from quadftc.sim.scenario import FaultSpec, ScenarioSpec
from quadftc.types import FloatArray

# the run's process is a fork of a server that has imported this, and built the usual solver
preload_in_fork_server(__name__, "quadftc.engine.run_warm")

CLOSE_S = 5.0  # a stopped child's last words and exit
_ROW, _MESSAGE = b"r", b"m"  # the first byte of what the child sends: a row, or a pickled tuple
_LATE = struct.Struct("<d")  # a row's lateness [s] after its tag; NaN: not timed (the first row)


class _ChildRun(ZenohRun):
    """The child's run: the parent watches the rows (one watch, not two)."""

    def observe(self, row: FloatArray) -> bool:
        return False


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
    run = _ChildRun(spec, fmu_path=fmu_path, mapping=mapping, options=ZenohOptions(separate_process=False))
    run.self_pace(pace_s)
    for fault in faults:
        run.add_fault(fault)
    lock = threading.Lock()

    def send(message: tuple) -> None:
        data = pickle.dumps(message)
        with lock:
            conn.send_bytes(_MESSAGE + data)

    def listen() -> None:
        while True:
            try:
                message = conn.recv()
            except (EOFError, OSError):  # the service is gone: nobody reads the rows any more
                run.stop()
                return
            if message[0] == "stop":
                run.stop()
            elif message[0] == "fault":
                try:
                    send(("fault", run.add_fault(message[1]), None))
                except ValueError as exc:
                    send(("fault", None, str(exc)))

    def send_row(row: FloatArray, late: float | None) -> None:
        data = _ROW + _LATE.pack(math.nan if late is None else late) + row.tobytes()
        with lock:
            conn.send_bytes(data)

    threading.Thread(target=listen, name="quadftc-run-commands", daemon=True).start()
    run.on_row = send_row  # from the loops' own thread: no hand-over to another per step
    try:
        run.run()
    finally:
        send(("end", RunStatus(run.status).value, run.error))
        conn.close()
        os._exit(0)  # the interpreter's teardown (Zenoh, fmpy, CasADi finalisers) only costs time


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
        self._pending: collections.deque[tuple] = collections.deque()
        self._k = 0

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
        if self._process is None or self.done or self._pending:
            return True
        try:
            return bool(self._conn.poll())
        except (EOFError, OSError):
            return True  # step() finds out what ended it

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
        self._send(("fault", spec))
        while True:
            message = self._read()  # the pipe itself: what is pending stays pending, in order
            if message is None or message[0] == "end":
                if message is not None:
                    self._pending.append(message)
                raise ValueError("the run ended before the fault could be applied")
            if message[0] != "fault":
                self._pending.append(message)  # a row that came first: step() takes it in order
                continue
            _, event, refused = message
            if refused is not None:
                raise ValueError(refused)
            self.schedule.add(spec, now_k=int(event["k"]))
            return self.record_fault(spec, int(event["k"]))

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
        self.status = RunStatus.running

    def _send(self, message: tuple) -> None:
        if self._conn is None:
            return
        try:
            self._conn.send(message)
        except (EOFError, OSError):  # it ended: what it said last is still in the pipe
            pass

    def _recv(self) -> tuple | None:
        """The next message: one read ahead (by add_fault), else the pipe's; None once it closed."""
        return self._pending.popleft() if self._pending else self._read()

    def _read(self) -> tuple | None:
        try:
            data = self._conn.recv_bytes()
        except (EOFError, OSError):
            return None
        if data[:1] == _ROW:
            (late,) = _LATE.unpack_from(data, 1)
            return ("row", data[1 + _LATE.size :], None if math.isnan(late) else late)
        message: tuple = pickle.loads(data[1:])  # from our own child, over its private pipe
        return message

    def _take(self, message: tuple) -> FloatArray:
        row: FloatArray = np.frombuffer(message[1], dtype=float).copy()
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
