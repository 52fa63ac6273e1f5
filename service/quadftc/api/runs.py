"""The run manager: every run flies in its own worker thread, driving a RunEngine (quadftc.engine).

A worker builds its engine, then steps it (as fast as it can in lock-step mode, paced to wall clock
x speed in real-time mode), hands the rows to the store in batches (every `flush_rows` rows or
`flush_interval_s` of wall time), publishes rows and events to the live streams and the viewer, and
recomputes the live metrics every `metrics_interval_s` (less often once that costs more than
METRICS_SHARE of the worker's time). After each batch it checks the disk budget
(max_stored_bytes): a run whose rows pass it prunes the oldest ended runs, or is stopped when none
is left to prune, so a long run cannot grow the database past the limit that its creation was
checked against (one run of the longest duration writes about 100 MiB). While a run flies, its engine's telemetry
is the one table of its rows in memory (live reads come from it: the last batch may not be on disk
yet); once it has ended and its last batch is on disk, the database is its only record.

Faults injected through the API reach the engine under the run's lock, between two steps: a fault
"now" takes effect at the step the worker flies next, and its event says which.
"""

from __future__ import annotations

import builtins
import logging
import math
import threading
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from quadftc.api.errors import Conflict, Invalid, NoRoom, NotFound
from quadftc.api.event_text import describe, with_description
from quadftc.api.parts import Viewer
from quadftc.api.plants import in_user_terms
from quadftc.api.schemas import PACING_RECENT_S, RunCreate, row_json
from quadftc.api.settings import Settings
from quadftc.api.streams import StreamHub
from quadftc.engine import EngineFactory, PlantRef, RunEngine, SelfPacing
from quadftc.sim.core import LIVE_STATUSES, RunStatus, start_refusal
from quadftc.sim.faults import refusal
from quadftc.sim.scenario import FaultSpec, ScenarioSpec, VehicleSpec
from quadftc.sim.status import RunEnded
from quadftc.sim.telemetry import COLUMNS
from quadftc.store import Store
from quadftc.store.sqlite import finite_json

log = logging.getLogger(__name__)

SHUTDOWN_REASON = "service shutting down"
# a real-time run whose engine keeps the clock itself (quadftc.engine.SelfPacing): how long its
# worker sleeps when no row is ready, so it wakes for a batch of rows rather than for every one
ROW_BATCH_S = 0.05
# The live metrics are recomputed over every row flown, so their cost grows with the flight (10 ms
# at 30,000 rows, a 10-minute flight): they are recomputed every metrics_interval_s, or less often
# where that would take more than this share of the worker's wall time.
METRICS_SHARE = 0.005


def next_metrics_at(now: float, cost_s: float, interval_s: float) -> float:
    """When to recompute the live metrics next, after a recomputation at `now` that took `cost_s`."""
    return now + max(interval_s, cost_s / METRICS_SHARE)


@dataclass(frozen=True)
class RunInfo:
    """What a viewer learns when a run starts."""

    id: str
    spec: ScenarioSpec
    mode: str
    speed: float
    dt: float
    n_steps: int
    plant: str


class Pacing:
    """How a real-time run keeps its schedule: the clock starts when the first row is out (k0, t0);
    step k is due to start at t0 + (k - k0) dt / speed, its lateness is when its row was out minus
    that. A step whose row came after the next step was due (lateness > one period) missed its
    deadline. The run's `pacing` field: {steps, missed, first_missed (the first ten, as steps after
    the first), late_ms_median, late_ms_p99, late_ms_max, recent}; `recent` has the same figures
    (but first_missed) for the steps of the last PACING_RECENT_S seconds, and `seconds`.
    """

    def __init__(self, period_s: float):
        self.period_s = period_s
        self._late_ms = np.empty(1024)  # grown by doubling: a report reads a view, never a copy of a list
        self.n = 0
        self.missed = 0
        self.first_missed: list[int] = []
        self.recent_steps = max(1, math.ceil(PACING_RECENT_S / period_s))

    def add(self, late_s: float) -> None:
        if self.n == self._late_ms.size:
            self._late_ms = np.concatenate([self._late_ms, np.empty(self.n)])
        self._late_ms[self.n] = late_s * 1e3
        self.n += 1
        if late_s > self.period_s:
            self.missed += 1
            if len(self.first_missed) < 10:
                self.first_missed.append(self.n)  # steps after the first

    def report(self) -> dict:
        late = self._late_ms[: self.n]
        recent = late[-self.recent_steps :]
        return {
            **_late_figures(late, self.missed),
            "first_missed": list(self.first_missed),
            "recent": {
                "seconds": min(PACING_RECENT_S, recent.size * self.period_s),
                **_late_figures(recent, int(np.count_nonzero(recent > self.period_s * 1e3))),
            },
        }


def _late_figures(late_ms: np.ndarray, missed: int) -> dict:
    if not late_ms.size:
        median = p99 = top = None
    else:  # one partition for both quantiles
        median, p99 = (float(x) for x in np.percentile(late_ms, (50, 99)))
        top = float(late_ms.max())
    return {
        "steps": int(late_ms.size),
        "missed": missed,
        "late_ms_median": median,
        "late_ms_p99": p99,
        "late_ms_max": top,
    }


class Run:
    """One live run and its worker thread."""

    def __init__(self, run_id: str, request: RunCreate, spec: ScenarioSpec, plant: PlantRef, manager: RunManager):
        self.id = run_id
        self.request = request
        self.spec = spec
        self.plant = plant
        self.mode = request.mode
        self.speed = request.speed
        self.created_at = time.time()
        self.started_at: float | None = None
        self.ended_at: float | None = None
        self.manager = manager
        self.engine: RunEngine | None = None
        self.status = RunStatus.created
        self.error: str | None = None
        self.metrics: dict | None = None
        self.k = 0
        self.dt: float | None = None
        self.n_steps: int | None = None
        self.events: list[dict] = []
        self._engine_events_seen = 0
        self.pacing_report: dict | None = None  # real-time runs: lateness (Pacing) as of the last metrics update
        self.lock = threading.Lock()  # serialises step() and add_fault()
        self.ready = threading.Event()  # set once the engine is built (or failed to build)
        self.stop_requested = threading.Event()
        self.stop_reason: str | None = None
        self.thread = threading.Thread(target=self._work, name=f"quadftc-run-{run_id}", daemon=True)
        self._spec_json = spec.model_dump(mode="json")  # immutable: dumped once, not on every GET
        self._request_json = request.model_dump(mode="json", exclude_none=True)

    # -- views --------------------------------------------------------------------------------

    def record(self) -> dict:
        """The run as the store keeps it (see quadftc.store.sqlite)."""
        return {
            "id": self.id,
            "name": self.spec.name,
            "status": self.status.value,
            "mode": self.mode,
            "speed": self.speed,
            "plant_id": self.plant.id,
            "spec": self._spec_json,
            "request": self._request_json,
            "columns": list(COLUMNS),
            "dt": self.dt,
            "n_steps": self.n_steps,
            "k": self.k,
            "created_at": self.created_at,
            "started_at": self.started_at,
            "ended_at": self.ended_at,
            "metrics": self.metrics,
            "error": self.error,
            "pacing": self.pacing_report,
        }

    @property
    def live(self) -> bool:
        return self.status.value in LIVE_STATUSES

    def rows(self, start: int, stop: int | None) -> tuple[np.ndarray, int]:
        """Rows with k in [start, stop) from the engine's telemetry, and how many it holds. The
        worker only appends (below n a row never changes), so this reads without the run's lock."""
        engine = self.engine
        if engine is None:
            return np.zeros((0, len(COLUMNS))), 0
        n = engine.telemetry.n
        return engine.telemetry.data[start : n if stop is None else min(stop, n)].copy(), n

    # -- control (request threads) ------------------------------------------------------------

    def add_fault(self, spec: FaultSpec, wait_s: float) -> dict:
        if not self.ready.wait(wait_s):
            raise Conflict(f"run {self.id} is still starting; try again")
        if spec.at_s is not None and spec.at_s > self.spec.duration_s:
            raise Invalid(f"fault at {spec.at_s} s lies after the run's end ({self.spec.duration_s} s)")
        with self.lock:
            engine = self.engine
            if engine is None or engine.done or not self.live or self.stop_requested.is_set():
                raise Conflict(f"run {self.id} is {self.status.value}: no faults can be added")
            try:
                engine.add_fault(spec)
            except RunEnded as exc:  # it ended as the fault came
                raise Conflict(f"run {self.id}: {exc}") from None
            except ValueError as exc:  # e.g. a fault in the past; the engine applied nothing
                raise Invalid(str(exc)) from None
            new = self._sync_events(engine, source="api")
        return new[-1]

    def request_stop(self, reason: str | None = None) -> None:
        self.stop_reason = reason
        self.stop_requested.set()

    # -- the worker ---------------------------------------------------------------------------

    def _work(self) -> None:
        m = self.manager
        try:
            factory = m.realtime_engine_factory if self.mode == "realtime" else m.engine_factory
            engine = factory(self.spec, self.plant)
        except Exception as exc:  # the run ends as failed with the reason; the service goes on
            log.exception("run %s: engine could not be built", self.id)
            self._finish(RunStatus.failed, f"could not start: {type(exc).__name__}: {exc}")
            return
        with self.lock:
            self.engine, self.dt, self.n_steps = engine, engine.dt, engine.n_steps
            self._sync_events(engine, source="scenario")
        self.ready.set()
        self.started_at = time.time()
        self.status = RunStatus.running
        m.store.update_run(
            self.id, status=self.status.value, dt=self.dt, n_steps=self.n_steps, started_at=self.started_at
        )
        m.call_viewer(
            "on_run_started", RunInfo(self.id, self.spec, self.mode, self.speed, self.dt, self.n_steps, self.plant.id)
        )
        status, error = self._fly(engine)
        self._finish(status, error)

    def _fly(self, engine: RunEngine) -> tuple[RunStatus, str | None]:
        m, s = self.manager, self.manager.settings
        pending: list[np.ndarray] = []
        last_flush = time.perf_counter()
        next_metrics = last_flush + s.metrics_interval_s
        k0 = engine.k
        pace = engine.dt / self.speed if self.mode == "realtime" else 0.0
        pacing = Pacing(pace) if pace else None
        clock = None  # real time: the wall time of the first row (starting the plant takes a while)
        self_paced = engine if pace and isinstance(engine, SelfPacing) else None
        if self_paced is not None:
            self_paced.self_pace(pace)
        try:
            while True:
                due = None if clock is None else clock + (engine.k - k0) * pace
                if self_paced is not None:  # the engine keeps the clock: wake for the rows it made meanwhile
                    while not self_paced.ready() and not self.stop_requested.wait(ROW_BATCH_S):
                        pass
                elif pace and due is not None:  # step k is due at clock + (k - k0) dt / speed: no drift,
                    delay = due - time.perf_counter()  # catch up when late
                    if delay > 0:
                        self.stop_requested.wait(delay)
                with self.lock:
                    if self.stop_requested.is_set():
                        engine.stop()
                        break
                    row = engine.step()
                    self._sync_events(engine, source="engine")
                if row is None:
                    break
                if pacing is not None:
                    if self_paced is not None:
                        late = self_paced.row_late_s
                        if late is not None:  # None: the first row, which starts the clock
                            pacing.add(late)
                    elif clock is None:
                        clock, k0 = time.perf_counter(), int(row[0])
                    else:
                        pacing.add(time.perf_counter() - due)
                self.k = int(row[0]) + 1
                pending.append(row)
                m.publish_row(self.id, row)
                now = time.perf_counter()
                if len(pending) >= s.flush_rows or now - last_flush >= s.flush_interval_s:
                    m.store.insert_rows(self.id, np.array(pending))
                    m.store.update_run(self.id, k=self.k)
                    pending, last_flush = [], now
                    full = m.room_for_rows()
                    if full is not None and not self.stop_requested.is_set():
                        log.warning("run %s stopped at step %d: %s", self.id, self.k, full)
                        self.request_stop(full)
                if now >= next_metrics:
                    with self.lock:
                        self.metrics = finite_json(engine.metrics())
                    if pacing is not None:
                        self.pacing_report = pacing.report()
                    next_metrics = next_metrics_at(now, time.perf_counter() - now, s.metrics_interval_s)
                if engine.done:
                    break
            status, error = RunStatus(engine.status), engine.error
            if status.value in LIVE_STATUSES:  # stopped before it flew a step, or an engine that did not say
                status = RunStatus.stopped if self.stop_requested.is_set() else RunStatus.finished
        except Exception as exc:  # an engine bug: the run fails with the reason, the service goes on
            log.exception("run %s: step %d raised", self.id, self.k)
            status, error = RunStatus.failed, f"step {self.k} raised {type(exc).__name__}: {exc}"
        finally:
            if pending:
                m.store.insert_rows(self.id, np.array(pending))
        if pacing is not None:
            self.pacing_report = pacing.report()
        if status is RunStatus.stopped and self.stop_reason:
            error = error or self.stop_reason
        try:
            self.metrics = finite_json(engine.metrics())
        except Exception as exc:
            log.exception("run %s: metrics failed", self.id)
            error = error or f"metrics failed: {type(exc).__name__}: {exc}"
        try:
            engine.close()
        except Exception:
            log.exception("run %s: engine close failed", self.id)
        return status, error

    def _sync_events(self, engine: RunEngine, source: str) -> list[dict]:
        """Publish the engine's (self.engine's) events not yet seen (call with the lock held)."""
        fresh = engine.events[self._engine_events_seen :]
        self._engine_events_seen = len(engine.events)
        return [self._publish_event(e, source) for e in fresh]

    def _publish_event(self, raw: dict, source: str) -> dict:
        event = {
            "id": len(self.events),
            "kind": raw["kind"],
            "k": int(raw["k"]),
            "t": float(raw["t"]),
            "params": finite_json(dict(raw.get("params", {}))),
            "source": raw.get("source", source),  # an engine may name it (e.g. "bus": a fault from outside the run)
            "created_at": time.time(),
        }
        if raw.get("requested_t") is not None:  # it takes effect later than the request asked
            event["requested_t"] = float(raw["requested_t"])
        event["description"] = describe(event)
        self.events.append(event)
        self.manager.publish_event(self.id, event)
        return event

    def _finish(self, status: RunStatus, error: str | None) -> None:
        m = self.manager
        if error is not None and self.plant.fmu_path is not None:  # no server path reaches the user
            error = in_user_terms(error, self.plant.fmu_path, self.plant.mapping, self.plant.name)
        if status is RunStatus.failed and not any(e["kind"] == "run_failed" for e in self.events):
            self._publish_event(
                {"kind": "run_failed", "k": self.k, "t": self.k * (self.dt or 0.0), "params": {"reason": error}},
                "service",
            )
        self.status, self.error, self.ended_at = status, error, time.time()
        self.ready.set()
        record = self.record()  # the run's fields as the store keeps them; the end settles these
        ended = ("status", "error", "k", "metrics", "ended_at", "dt", "n_steps", "pacing")
        final = m.store.update_run(self.id, **{name: record[name] for name in ended})
        try:
            final.result()  # every batch handed over before this one is on disk too
        except Exception:
            log.exception("run %s: final write failed", self.id)
        m.hub.publish(
            self.id,
            {
                "type": "status",
                "run_id": self.id,
                "status": status.value,
                "k": self.k,
                "metrics": self.metrics,
                "error": error,
            },
            end=True,
        )
        if hasattr(m.viewer, "on_run_ended"):
            verdict = self.metrics or {}
            m.call_viewer("on_run_ended", self.id, status.value, verdict.get("outcome"), verdict.get("outcome_reason"))
        m.ended(self)


class RunManager:
    """Creates, tracks, stops and deletes runs; the single owner of the run worker threads."""

    def __init__(
        self,
        settings: Settings,
        store: Store,
        hub: StreamHub,
        engine_factory: EngineFactory,
        plant_ref: Callable[[str], PlantRef],
        viewer: Viewer | None = None,
        realtime_engine_factory: EngineFactory | None = None,
    ):
        self.settings = settings
        self.store = store
        self.plant_ref = plant_ref
        self.hub = hub
        self.engine_factory = engine_factory
        self.realtime_engine_factory = realtime_engine_factory or engine_factory  # for mode "realtime"
        self.viewer = viewer
        self.viewer_errors = 0
        self._runs: dict[str, Run] = {}  # runs whose worker has not yet ended
        self._lock = threading.Lock()
        self._room_lock = threading.Lock()  # one pruning at a time: two runs never pick the same victim
        self._closing = False

    # -- publication (worker threads) ---------------------------------------------------------

    def publish_row(self, run_id: str, row: np.ndarray) -> None:
        if self.hub.wants(run_id):
            self.hub.publish(run_id, {"type": "row", "run_id": run_id, "row": row_json(row)})
        self.call_viewer("on_row", run_id, row)

    def publish_event(self, run_id: str, event: dict) -> None:
        self.store.insert_events(run_id, [event])
        self.hub.publish(run_id, {"type": "event", "run_id": run_id, "event": event})
        self.call_viewer("on_event", run_id, event)

    def call_viewer(self, hook: str, *args) -> None:
        if self.viewer is None:
            return
        try:
            getattr(self.viewer, hook)(*args)
        except Exception:
            self.viewer_errors += 1
            if self.viewer_errors == 1 or self.viewer_errors % 1000 == 0:
                log.exception("viewer hook %s failed (%d failures so far)", hook, self.viewer_errors)

    def ended(self, run: Run) -> None:
        with self._lock:
            if self._runs.get(run.id) is run:
                del self._runs[run.id]

    # -- requests -----------------------------------------------------------------------------

    def create(self, request: RunCreate) -> dict:
        plant = self.plant_ref(request.plant)
        spec = _with_vehicle(request.scenario_spec(), plant)
        _check_flyable(spec)
        for fault in spec.faults:
            _check_applicable(fault, plant)
        _check_start(spec, plant)
        self._make_room()
        with self._lock:
            if self._closing:
                raise Conflict("the service is shutting down")
            live = sum(1 for r in self._runs.values() if r.live)
            if live >= self.settings.max_live_runs:
                raise Conflict(f"{live} runs are flying, the most this service flies at once (settings: max_live_runs)")
            run = Run(uuid.uuid4().hex[:12], request, spec, plant, self)
            self._runs[run.id] = run
        try:
            self.store.insert_run(run.record()).result()
        except Exception:
            self.ended(run)
            raise
        with self._lock:  # shutdown joins exactly the workers started before it began
            if self._closing:
                del self._runs[run.id]
                self.store.update_run(
                    run.id, status=RunStatus.stopped.value, error=SHUTDOWN_REASON, ended_at=time.time()
                )
                raise Conflict("the service is shutting down")
            run.thread.start()
        return run.record()

    def _make_room(self) -> None:
        """Keep the store within its limits before a run is added: the oldest ended runs are deleted
        (unless pruning is off), and a run that would pass a limit nothing can be pruned for is a 507."""
        over = self._prune_while(self._over_limit)
        if over is not None:
            hint = "" if self.settings.prune_oldest_runs else ", or allow pruning (settings: prune_oldest_runs)"
            raise NoRoom(f"{over}: delete ended runs (DELETE /api/runs/{{id}}) or raise the limit{hint}")

    def room_for_rows(self) -> str | None:
        """After a flying run wrote rows: the oldest ended runs pruned while the database is over
        max_stored_bytes (unless pruning is off); why the run must stop when it still is, else None."""
        over = self._prune_while(self._over_bytes)
        if over is None:
            return None
        return f"storage limit: {over}; the run was stopped there, its rows so far are kept"

    def _prune_while(self, over_limit: Callable[[], str | None]) -> str | None:
        """Delete the oldest ended runs while `over_limit` names a limit passed (only when pruning is
        on); the limit still passed once nothing is left to delete, or None."""
        with self._room_lock:
            while (over := over_limit()) is not None:
                candidates = self.store.oldest_ended_runs(8) if self.settings.prune_oldest_runs else []
                victim = next((run_id for run_id in candidates if self._live(run_id) is None), None)
                if victim is None:
                    return over
                self.store.delete_run(victim).result()
                log.info("pruned the oldest ended run %s to make room (%s)", victim, over)
            return None

    def _over_limit(self) -> str | None:
        count = self.store.count_runs()
        if count >= self.settings.max_stored_runs:
            return f"the service stores {count} runs, its limit (settings: max_stored_runs)"
        return self._over_bytes()

    def _over_bytes(self) -> str | None:
        used, limit = self.store.used_bytes(), self.settings.max_stored_bytes
        if used >= limit:
            return f"the runs use {used} bytes of the database, its limit is {limit} (settings: max_stored_bytes)"
        return None

    def _live(self, run_id: str) -> Run | None:
        with self._lock:
            return self._runs.get(run_id)

    def get_live(self, run_id: str) -> dict | None:
        """The record of a live run, from memory (never blocks on the database); None otherwise."""
        run = self._live(run_id)
        return None if run is None else run.record()

    def get(self, run_id: str) -> dict:
        record = self.get_live(run_id)
        if record is not None:
            return record
        record = self.store.get_run(run_id)
        if record is None:
            raise NotFound(f"unknown run {run_id!r}")
        return record

    def list(self) -> list[dict]:
        records = {r["id"]: r for r in self.store.list_runs()}
        with self._lock:
            live = list(self._runs.values())
        for run in live:
            records[run.id] = run.record()
        return sorted(records.values(), key=lambda r: (r["created_at"], r["id"]))

    def add_fault(self, run_id: str, spec: FaultSpec) -> dict:
        run = self._live(run_id)
        if run is None:
            record = self.get(run_id)  # NotFound for an unknown run
            raise Conflict(f"run {run_id} is {record['status']}: no faults can be added")
        _check_applicable(spec, run.plant)
        return run.add_fault(spec, wait_s=self.settings.shutdown_timeout_s)

    def stop(self, run_id: str, reason: str | None = None) -> dict:
        run = self._live(run_id)
        if run is None:
            record = self.get(run_id)
            raise Conflict(f"run {run_id} is already {record['status']}")
        run.request_stop(reason)
        _join(run, self.settings.shutdown_timeout_s)
        return self.get(run_id)

    def delete(self, run_id: str) -> None:
        if self._live(run_id) is not None:
            self.stop(run_id, "deleted")
        if self._live(run_id) is not None:
            raise Conflict(f"run {run_id} did not stop in time; try again")
        if not self.store.delete_run(run_id).result():
            raise NotFound(f"unknown run {run_id!r}")

    def telemetry(self, run_id: str, start: int, stop: int | None) -> tuple[np.ndarray, int]:
        """Rows with k in [start, stop) and the number of rows recorded so far."""
        run = self._live(run_id)
        if run is not None:
            return run.rows(start, stop)
        record = self.get(run_id)
        return self.store.rows(run_id, record["columns"], start, stop), self.store.count_rows(run_id)

    # builtins.list: in this class `list` names the method above
    def events(self, run_id: str, start: int = 0, limit: int | None = None) -> builtins.list[dict]:
        run = self._live(run_id)
        if run is not None:
            events = list(run.events)
            return events[start : None if limit is None else start + limit]
        self.get(run_id)
        return [with_description(e) for e in self.store.events(run_id, start, limit)]

    def live_count(self) -> int:
        with self._lock:
            return sum(1 for r in self._runs.values() if r.live)

    def uses_plant(self, plant_id: str) -> bool:
        with self._lock:
            return any(r.plant.id == plant_id for r in self._runs.values())

    # -- life cycle ---------------------------------------------------------------------------

    def shutdown(self) -> None:
        """Stop every run (they end as stopped), wait for their last rows to reach the store."""
        with self._lock:
            self._closing = True
            runs = [r for r in self._runs.values() if r.thread.ident is not None]
        for run in runs:
            run.request_stop(SHUTDOWN_REASON)
        deadline = time.monotonic() + self.settings.shutdown_timeout_s
        for run in runs:
            run.thread.join(max(0.0, deadline - time.monotonic()))
            if run.thread.is_alive():
                log.error(
                    "run %s did not end within %.0f s of shutdown; marking it stopped",
                    run.id,
                    self.settings.shutdown_timeout_s,
                )
                self.store.update_run(
                    run.id, status=RunStatus.stopped.value, error=SHUTDOWN_REASON, k=run.k, ended_at=time.time()
                )


def _check_flyable(spec: ScenarioSpec) -> None:
    """The controller's config and the reference of `spec` can be built (Invalid, a 422, if not):
    what the schema alone cannot say (a T_bar that the tightening (6) leaves no input set for, a
    duration shorter than one step) is refused at creation rather than failing, or hanging, the
    run in its worker."""
    from quadftc.sim.binding import make_reference

    try:
        cfg = spec.controller_config
        make_reference(spec.reference)
    except ValueError as exc:
        raise Invalid(f"the scenario cannot be flown: {exc}") from None
    if round(spec.duration_s / cfg.dt) < 1:
        raise Invalid(
            f"the scenario cannot be flown: duration_s = {spec.duration_s} s is shorter than one "
            f"inner step ({cfg.dt} s)"
        )


def _with_vehicle(spec: ScenarioSpec, plant: PlantRef) -> ScenarioSpec:
    """`spec` with the vehicle the plant gives the controller; a vehicle the rotors cannot hold in
    a hover is refused (a 422) with the arithmetic."""
    own = VehicleSpec.model_validate(plant.vehicle) if plant.vehicle is not None else VehicleSpec()
    stated = spec.vehicle
    if stated is not None and (stated.params, stated.T_max) != (own.params, own.T_max):
        # a run record's spec may be sent again as it is; any other vehicle is not the one flown
        raise Invalid(
            f"the scenario states a vehicle other than plant {plant.name}'s: the vehicle comes from the "
            "plant (its FMU's mapped parameters or its upload); leave `vehicle` out"
        )
    why = own.hover_refusal()
    if why is not None:
        raise Invalid(f"plant {plant.name}: {why}")
    return spec if plant.vehicle is None else spec.with_overrides(vehicle=own)


def _check_applicable(fault: FaultSpec, plant: PlantRef) -> None:
    """A fault the plant has no inputs for is refused (a 422) before it can fail a run."""
    why = refusal(fault, plant.missing_inputs, plant.name)
    if why is not None:
        raise Invalid(why)


def _check_start(spec: ScenarioSpec, plant: PlantRef) -> None:
    """A start the plant cannot be told (no parameter for a non-zero initial value) is a 422."""
    why = start_refusal(spec, plant.missing_initial, plant.name)
    if why is not None:
        raise Invalid(why)


def _join(run: Run, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while run.thread.ident is None and time.monotonic() < deadline:  # registered, worker about to start
        time.sleep(0.005)
    if run.thread.ident is not None:
        run.thread.join(max(0.0, deadline - time.monotonic()))
