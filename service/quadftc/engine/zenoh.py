"""The controller's loops and the plant as separate Zenoh participants: a run engine with the same
surface as quadftc.engine.inprocess.InProcessRun, so the CLI, the service and the reproduction can
fly either and get the same telemetry, sample for sample.

The lock-step protocol (quadftc.bus.lockstep) runs in a background thread; each inner step's
telemetry row is built there (from the plant state as it came over the wire and the control step)
and handed to `step()` through a small bounded queue. The bound is what paces the loops: a
consumer that paces itself paces the flight, and a fault injected "now" lands within a couple of
steps of what that consumer has seen. A real-time consumer may instead have the loops keep the wall
clock themselves (`self_pace`): the loops' thread sleeps until each step is due, with its state
already waiting, and the consumer takes the rows in batches (`ready`) with the lateness the loops
measured (`row_late_s`). That saves two thread wake-ups per step, most of a real-time run's CPU.
By default the plant node
runs in its own process: an FMU is native code, and a crash there must fail the run, not the caller.
"""

from __future__ import annotations

import math
import queue
import threading
import time
import uuid
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from enum import Enum
from pathlib import Path
from typing import Any, Final, TypedDict

import zenoh

from quadftc.bus import keys
from quadftc.bus.affinity import pinned
from quadftc.bus.codec import faults_from_json, faults_to_json
from quadftc.bus.ctrl_node import RunOutcome, wait_for_plant
from quadftc.bus.embedded import fly_embedded, fly_on_session
from quadftc.bus.lockstep import FaultsAt, InnerFn, OuterFn, PlantUnavailable
from quadftc.bus.messages import Event, Phase, RunRequest
from quadftc.bus.security import BusAuth, TlsFiles
from quadftc.bus.session import BusConfig, open_session
from quadftc.control.controller import compose
from quadftc.control.inner import InnerSample
from quadftc.control.outer import OuterSample
from quadftc.plant.fmu_factory import FmuFactory
from quadftc.plant.interface import Faults, PlantState
from quadftc.sim.core import RunCore, RunResult, RunStatus, initial_state, run_to_end
from quadftc.sim.rows import telemetry_row
from quadftc.sim.scenario import FaultSpec, ScenarioSpec
from quadftc.types import FloatArray


class _End(Enum):
    """The last item the loops' thread puts on the row queue; an enum, so its type tells it from a row."""

    DONE = "done"


_DONE: Final = _End.DONE


class _Stopped(Exception):
    """Raised inside the loops' thread to end a run that was asked to stop."""


@dataclass(frozen=True)
class ZenohOptions:
    """How the participants find each other. Empty connect: the embedded default (a plant node
    spawned here, loopback peers, no router). With connect endpoints: a remote plant node named
    `plant` that announced itself (quadftc plant --name NAME) reached through them."""

    connect: tuple[str, ...] = ()
    listen: tuple[str, ...] = ()
    plant: str = "quadrotor"
    separate_process: bool = True
    start_timeout_s: float = 30.0
    # The plant's watchdog: no command for this long -> its safety policy. Generous by default
    # because a consumer may hold the loops back (e.g. a slow database batch) in lock-step mode.
    watchdog_s: float = 5.0
    queue_rows: int = 2  # rows the loops may run ahead of the consumer
    # Real time: the plant keeps the wall clock (x speed) and holds the last command when one is
    # late (sample-and-hold). Off: lock-step, the flight cannot depend on timing.
    realtime: bool = False
    speed: float | None = None
    session: zenoh.Session | None = None  # an open session to fly a remote plant through (not closed here)
    # With connect endpoints: the credentials the session presents (and its listeners accept), TLS files.
    auth: BusAuth | None = None
    tls: TlsFiles | None = None
    # True: the outer loop as a participant of its own (Fig. 2): it follows the plant state every
    # N-th sample and publishes q^r, u_T; the inner loop waits for that sample at outer instants.
    # False (default): the outer loop runs in the controller's loop and still publishes its sample
    # on ctrl/outer. Same flight bit for bit; inline saves a Zenoh hop per outer step, which is
    # why it is the default (`quadftc bench cosim` flies both forms).
    outer_participant: bool = False
    # Batch runs (run()) only: pin this process and the plant process it spawns to one CPU
    # (quadftc.bus.affinity says why). None: leave the affinity alone.
    pin_cpu: int | None = None


def foreign_fault_event(applied: Faults | None, at_k: int, applied_k: int, dt: float) -> dict[str, Any]:
    """The event record of a fault the plant applied (at step applied_k, meant for at_k) that the
    run did not command; None: the plant's report of it did not decode."""
    faults = None if applied is None else faults_to_json(applied)
    return {
        "kind": "foreign_fault",
        "k": at_k,
        "t": at_k * dt,
        "params": {"faults": faults, "applied_k": applied_k},
        "source": "bus",
    }


class _Loops(TypedDict):
    """The controller's side of a run, as fly_embedded and fly_on_session take it."""

    inner: InnerFn
    N: int
    outer: OuterFn | None
    outer_participant: OuterFn | None
    faults_at: FaultsAt | None
    on_state: Callable[[PlantState], None] | None
    start_timeout_s: float
    keep: bool
    on_plant_event: Callable[[Event], None] | None
    before_state: Callable[[int], None] | None


# self_pace: the row queue holds this much wall time of rows on top of queue_rows, so a consumer
# that takes them in batches never holds back the loops that keep the clock
_PACED_QUEUE_S = 0.25


class ZenohRun(RunCore):
    """One run over Zenoh. Same surface as InProcessRun: step(), add_fault(), metrics(), stop()."""

    def __init__(
        self,
        spec: ScenarioSpec,
        fmu_path: str | Path | None = None,
        mapping: str | Path | None = None,
        options: ZenohOptions | None = None,
    ):
        super().__init__(spec)
        self.options = options or ZenohOptions()
        self.fmu_path, self.mapping = fmu_path, mapping
        # how the loops' thread ended: the controller's outcome, what it raised, or nothing yet
        self.outcome: RunOutcome | Exception | None = None
        # telemetry rows with their lateness (self-paced, else None), then _DONE
        self._rows: queue.Queue[tuple[FloatArray, float | None] | _End] = queue.Queue(maxsize=self.options.queue_rows)
        self._pace_s: float | None = None  # self_pace: wall seconds per step, kept by the loops
        self._clock: float | None = None  # self-paced: perf_counter() when state 0 came; step k is due k pace later
        self.row_late_s: float | None = None  # self-paced: how late the row step() returned last was made
        self._lock = threading.Lock()  # the schedule is read by the loops, extended by add_fault
        self._stop = threading.Event()
        self._state: PlantState | None = None
        self._faults = Faults()
        self._next_fault_k = 0
        self._k = 0
        self._thread: threading.Thread | None = None
        self._direct = False  # run(): the loops append rows themselves, no consumer thread

    # -- the engine surface ---------------------------------------------------------------
    @property
    def k(self) -> int:
        return self._k

    def self_pace(self, step_wall_s: float) -> None:
        """Before the first step: the loops keep the wall clock, one step per `step_wall_s`
        (quadftc.engine.SelfPacing). Step k is due k step_wall_s after state 0 came; its row's
        lateness is when the row was made minus that."""
        if self._thread is not None:
            raise RuntimeError("self_pace must be set before the first step")
        if not (math.isfinite(step_wall_s) and step_wall_s > 0):
            raise ValueError(f"step_wall_s must be > 0, got {step_wall_s!r}")
        self._pace_s = step_wall_s
        extra = math.ceil(_PACED_QUEUE_S / step_wall_s)
        self._rows = queue.Queue(maxsize=self.options.queue_rows + extra)

    def ready(self) -> bool:
        """True when step() would return without waiting for the loops (or has yet to start them)."""
        return self._thread is None or self.done or not self._rows.empty()

    def step(self) -> FloatArray | None:
        """The telemetry row of the next step, as soon as the loops produced it (None once done)."""
        if self.done:
            return None
        if self._thread is None:
            self._start()
        got = self._rows.get()  # the loops' thread always ends with _DONE, whatever happens
        if got is _DONE:
            self._conclude()
            return None
        item, self.row_late_s = got
        self.telemetry.append(item)
        self._k = int(item[0]) + 1
        if self.observe(item):  # lost: the run ends at this row, the loops are told to stop
            self._stop.set()
            return item
        if self._k >= self.n_steps:
            self._wait_thread()
            self._conclude()
        return item

    def add_fault(self, spec: FaultSpec) -> dict[str, Any]:
        with self._lock:
            k = self.schedule.add(spec, now_k=self._next_fault_k)
        return self.record_fault(spec, k)

    def stop(self) -> None:
        self._stop.set()
        if not self.done:
            self.status = RunStatus.stopped

    def run(self) -> RunResult:
        """Fly to the end in the calling thread: rows go straight into the telemetry, without the
        hand-over to a consumer thread that `step()` needs (one thread wake-up less per step)."""
        if self._thread is not None:  # already flying through step(): go on that way
            return run_to_end(self)
        t0 = time.perf_counter()
        self._direct = True
        self.status = RunStatus.running
        try:
            with pinned(self.options.pin_cpu):
                self._fly()
        finally:
            self.close()
        self._conclude()
        return RunResult(
            self.spec, self.telemetry, self.metrics(), self.status, self.error, self.events, time.perf_counter() - t0
        )

    def close(self) -> None:
        self._stop.set()
        while self._thread is not None and self._thread.is_alive():
            try:  # drain, so a loops' thread blocked on a full queue sees the stop
                self._rows.get(timeout=0.05)
            except queue.Empty:
                pass
        self._wait_thread()

    # -- the loops' side (background thread) ----------------------------------------------
    def _start(self) -> None:
        self.status = RunStatus.running
        self._thread = threading.Thread(target=self._fly, name=f"zenoh-run-{self.spec.name}", daemon=True)
        self._thread.start()

    def _fly(self) -> None:
        opt = self.options
        try:  # a request that fails its own checks must end the run, not the thread
            request = RunRequest(
                run_id=self._run_id(),
                dt=self.dt,
                n_steps=self.n_steps,
                initial=initial_state(self.spec),
                watchdog_s=opt.watchdog_s,
                realtime=opt.realtime,
                speed=opt.speed if opt.speed is not None else (1.0 if opt.realtime else None),
            )
            self.outcome = self._launch(request)
        except _Stopped:
            pass
        except Exception as exc:  # reported, never a dead thread with the reason gone
            self.outcome = exc
        finally:
            if not self._direct:
                self._rows.put(_DONE)  # blocks while the queue is full: a consumer or close() drains it

    def _run_id(self) -> str:
        """A fresh run id; on a remote plant node it carries the plant's name, so the access
        control of the session the node joined confines that node's user to its own runs."""
        own = uuid.uuid4().hex[:12]
        opt = self.options
        return keys.plant_run_id(opt.plant, own) if opt.session is not None or opt.connect else own

    def _launch(self, request: RunRequest) -> RunOutcome:
        split = self.options.outer_participant
        loops = _Loops(
            inner=self._inner,
            N=self.cfg.N,
            outer=None if split else self._outer,
            outer_participant=self._outer if split else None,
            faults_at=self._faults_at,
            on_state=self._on_state,
            start_timeout_s=self.options.start_timeout_s,
            keep=False,  # the rows go into self.telemetry: the outcome need not hold every sample too
            on_plant_event=self._on_plant_event,
            before_state=self._before_state if self._pace_s is not None else None,
        )
        if self.options.session is not None:
            return self._fly_on(self.options.session, request, loops)
        if not self.options.connect:
            return fly_embedded(
                request,
                FmuFactory(self.fmu_path, self.mapping),
                separate_process=self.options.separate_process,
                **loops,
            )
        return self._fly_remote(request, loops)

    def _fly_remote(self, request: RunRequest, loops: _Loops) -> RunOutcome:
        opt = self.options
        cfg = BusConfig(connect=tuple(opt.connect), listen=tuple(opt.listen), auth=opt.auth, tls=opt.tls)
        where = ", ".join(cfg.connect)
        if opt.auth is None:
            where += " (no bus credentials were given: a plant that asks for them does not let this session in)"
        with open_session(cfg) as session:
            return self._fly_on(session, request, loops, where=where)

    def _fly_on(
        self, session: zenoh.Session, request: RunRequest, loops: _Loops, where: str = "the service's Zenoh session"
    ) -> RunOutcome:
        name = self.options.plant
        if not wait_for_plant(session, name, self.options.start_timeout_s):
            raise PlantUnavailable(
                f"no plant node {name!r} seen through {where} within {self.options.start_timeout_s} s"
            )
        return fly_on_session(session, request, plant=name, **loops)

    def _before_state(self, k: int) -> None:
        """Self-paced: sleep until step k is due (its state has come by then, the plant answers at
        once). Not for the last state, which takes no command: its plant may be gone by then."""
        clock, pace = self._clock, self._pace_s
        if clock is None or pace is None or k >= self.n_steps:  # state 0: the clock starts when it comes
            return
        delay = clock + k * pace - time.perf_counter()
        if delay > 0 and self._stop.wait(delay):
            raise _Stopped()

    def _on_state(self, state: PlantState) -> None:
        if self._stop.is_set() or self.state_lost(state.k, state.p, state.v, state.q, state.omega):
            raise _Stopped()
        if self._clock is None and self._pace_s is not None:
            self._clock = time.perf_counter()
        self._state = state

    def _on_plant_event(self, event: Event) -> None:
        """A fault the plant applied that this run's schedule does not hold came from someone else
        on the bus: it goes into the run's events, with the bus as its source (a Zenoh callback)."""
        if event.kind != "fault_applied":
            return
        try:
            at_k = int(event.detail["at_k"])
            applied = faults_from_json(event.detail["faults"])
        except (KeyError, TypeError, ValueError):
            applied, at_k = None, event.k
        with self._lock:
            if applied is not None and applied.key() == self.schedule.faults_at(at_k).key():
                return
            self.events.append(foreign_fault_event(applied, at_k, event.k, self.dt))

    def _faults_at(self, k: int) -> Faults:
        with self._lock:
            self._faults = self.schedule.faults_at(k)
            self._next_fault_k = k + 1
        return self._faults

    def _outer(self, k: int, t: float, p: FloatArray, v: FloatArray) -> OuterSample:
        return self.controller.outer.step(k, p, v)

    def _inner(self, k: int, q: FloatArray, omega: FloatArray, outer: OuterSample) -> InnerSample:
        inner = self.controller.inner.step(k, q, omega, outer)
        ctrl = compose(outer, inner, k % self.cfg.N == 0)
        state = self._state
        assert state is not None, "on_state has given the state of step k before its inner step"
        row = telemetry_row(k, self.dt, state, ctrl, self.reference, self._faults, self.cfg)
        if self._direct:
            self.telemetry.append(row)
            self._k = k + 1
            if self.observe(row):  # lost: the next state ends the loops
                self._stop.set()
            return inner
        late = None
        if self._clock is not None and self._pace_s is not None and k > 0:
            late = time.perf_counter() - (self._clock + k * self._pace_s)
        while True:
            try:
                self._rows.put((row, late), timeout=0.1)
                return inner
            except queue.Full:
                if self._stop.is_set():
                    raise _Stopped() from None

    # -- how it ended -----------------------------------------------------------------------
    def _wait_thread(self) -> None:
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=10.0)

    def _conclude(self) -> None:
        if self.status in (RunStatus.stopped, RunStatus.lost):
            return
        outcome = self.outcome
        if isinstance(outcome, PlantUnavailable):  # its message says what the plant did
            self.fail(str(outcome))
        elif isinstance(outcome, Exception):
            self.fail(f"{type(outcome).__name__}: {outcome}")
        elif outcome is None:
            self.fail("the co-simulation ended without an outcome")
        elif outcome.phase is not Phase.done or self._k < self.n_steps:
            self.fail(outcome.reason or f"ended at step {self._k} of {self.n_steps}")
        else:
            self.status = RunStatus.finished


def fly_zenoh(
    spec: ScenarioSpec,
    fmu_path: str | Path | None = None,
    mapping: str | Path | None = None,
    connect: Iterable[str] = (),
    listen: Iterable[str] = (),
    plant: str = "quadrotor",
    separate_process: bool = True,
    pin_cpu: int | None = None,
    auth: BusAuth | None = None,
    tls: TlsFiles | None = None,
) -> RunResult:
    """Fly `spec` to the end with the loops and the plant as Zenoh participants."""
    options = ZenohOptions(
        connect=tuple(connect),
        listen=tuple(listen),
        plant=plant,
        separate_process=separate_process,
        pin_cpu=pin_cpu,
        auth=auth,
        tls=tls,
    )
    return ZenohRun(spec, fmu_path=fmu_path, mapping=mapping, options=options).run()
