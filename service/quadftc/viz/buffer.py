"""Per-run buffers: the latest-value hand-over between the service's threads and the view's thread.

A buffer is bounded: it keeps at most `capacity` rows, evenly spaced over the run. Every row is kept
until the buffer is full; then every other kept row is dropped and only every second row is kept
from then on (the stride doubles), so a long run costs the same memory as a short one and the
trail, the charts and replay show it whole at a coarser step. The newest row is kept apart
(`latest()`) so that the live pose follows every step.

Writers (the service's run threads, through FlightView.on_row / on_event) only copy a row into a
preallocated array under a short lock. The view's thread takes a snapshot `(array, n)` under the same
lock and reads rows [0, n) without it: a writer never rewrites a kept row, and a compaction writes
into a new array, so the snapshot's array stays valid and unchanged below n. `stride` tells the
view when the kept rows were laid out anew.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field

import numpy as np

from quadftc.api.charts import CHARTS
from quadftc.api.event_text import with_description
from quadftc.sim.core import RunStatus
from quadftc.sim.telemetry import COLUMNS, INDEX
from quadftc.types import FloatArray
from quadftc.viz.events import event_key

N_COLUMNS = len(COLUMNS)
CAPACITY = 8192  # rows kept per run: the charts show 400 points, the trail is a line
# Columns a chart shows as running sums over the outer-step rows: the buffer sums every row, kept
# or not, so that a sum survives decimation (a running sum's samples stay exact when rows are dropped).
SUMMED = tuple(dict.fromkeys(c for chart in CHARTS for c in chart.cumulative))
_SUMMED = [INDEX[c] for c in SUMMED]
_OUTER = INDEX["outer"]


@dataclass
class RunBuffer:
    run_id: str
    spec: dict = field(default_factory=dict)
    reference: FloatArray | None = None  # (n, 3) desired path [m]
    status: str = RunStatus.running.value
    n_steps: int | None = None  # rows the whole run will have, when known
    capacity: int = CAPACITY

    def __post_init__(self):
        self._lock = threading.Lock()
        self.capacity = max(int(self.capacity) // 2 * 2, 16)  # even: a compaction halves it exactly
        self._rows = np.full((self.capacity, N_COLUMNS), np.nan)
        self._sums = np.zeros((self.capacity, len(SUMMED)))  # per kept row: the running sums up to it
        self._running = np.zeros(len(SUMMED))
        self._n = 0
        self._seen = 0  # rows appended, kept or not
        self.stride = 1  # every stride-th row is kept
        self._latest: FloatArray | None = None
        self._events: list[dict] = []
        self._event_keys: set[tuple] = set()
        self.version = 0  # bumped on every change other than a row (events, status), for the view
        self.outcome: str | None = None  # the verdict, once the run has ended (quadftc.sim.verdict)
        self.outcome_reason: str | None = None

    @classmethod
    def from_telemetry(
        cls,
        run_id: str,
        rows: FloatArray,
        status: str = RunStatus.finished.value,
        spec: dict | None = None,
        events: list[dict] | None = None,
    ) -> RunBuffer:
        rows = np.asarray(rows, dtype=float)
        if rows.ndim != 2 or rows.shape[1] != N_COLUMNS:
            raise ValueError(f"telemetry must have shape (n, {N_COLUMNS}), got {rows.shape}")
        buf = cls(run_id, spec=dict(spec or {}), status=status)
        while len(rows) > buf.stride * buf.capacity:
            buf.stride *= 2
        kept = rows[:: buf.stride]
        buf._rows[: len(kept)] = kept
        outer = rows[:, [_OUTER]] > 0.5
        sums = np.cumsum(np.where(outer, np.nan_to_num(rows[:, _SUMMED]), 0.0), axis=0)
        buf._sums[: len(kept)] = sums[:: buf.stride]
        if len(rows):
            buf._running = sums[-1].copy()
        buf._n, buf._seen = len(kept), len(rows)
        buf._latest = rows[-1].copy() if len(rows) else None
        for e in events or ():
            buf.add_event(e)
        return buf

    # -- writers (any thread) ------------------------------------------------------------------
    def append(self, row: FloatArray) -> None:
        with self._lock:
            self._latest = np.array(row, dtype=float)
            if row[_OUTER] > 0.5:
                self._running += np.nan_to_num(self._latest[_SUMMED])
            keep = self._seen % self.stride == 0
            self._seen += 1
            if not keep:
                return
            if self._n == self.capacity:
                self._compact()
                if (self._seen - 1) % self.stride:
                    return
            self._rows[self._n] = row
            self._sums[self._n] = self._running
            self._n += 1

    def _compact(self) -> None:
        """Drop every other kept row into a new array (readers holding the old one keep it whole)."""
        half = np.full_like(self._rows, np.nan)
        kept = self._rows[::2]
        half[: len(kept)] = kept
        sums = np.zeros_like(self._sums)
        sums[: len(kept)] = self._sums[::2]
        self._rows, self._sums, self._n = half, sums, len(kept)
        self.stride *= 2

    def add_event(self, event: dict) -> bool:
        """Record an event once (duplicates by kind, step and params are ignored), with its
        description (the service's, or made here once: the view shows it at every text refresh); True if new."""
        key = event_key(event)
        with self._lock:
            if key in self._event_keys:
                return False
            self._event_keys.add(key)
            self._events.append(with_description(event))
            self.version += 1
            return True

    def set_status(self, status: str) -> None:
        with self._lock:
            self.status = str(status)
            self.version += 1

    def set_verdict(self, outcome: str | None, reason: str | None) -> None:
        """The run's verdict (its metrics' outcome and outcome_reason), once it has one."""
        with self._lock:
            self.outcome, self.outcome_reason = outcome, reason
            self.version += 1

    def lost_reason(self) -> str | None:
        """Why the vehicle was lost (its run_lost event), or None."""
        with self._lock:
            lost = [e for e in self._events if e.get("kind") == "run_lost"]
        return str((lost[-1].get("params") or {}).get("reason", "the vehicle was lost")) if lost else None

    # -- readers (the view's thread) -----------------------------------------------------------
    def snapshot(self) -> tuple[FloatArray, list[dict], str, int]:
        """(kept rows (n, C), events, status, version), consistent with each other."""
        rows, _sums, events, status, version = self.snapshot_with_sums()
        return rows, events, status, version

    def snapshot_with_sums(self) -> tuple[FloatArray, dict[str, FloatArray], list[dict], str, int]:
        """As snapshot(), with the running sums of the SUMMED columns at each kept row."""
        with self._lock:
            n = self._n
            sums = {c: self._sums[:n, i] for i, c in enumerate(SUMMED)}
            return self._rows[:n], sums, list(self._events), self.status, self.version

    @property
    def n(self) -> int:
        return self._n

    @property
    def seen(self) -> int:
        """Rows appended (the run's rows so far), kept or not."""
        return self._seen

    def latest(self) -> FloatArray | None:
        """The newest row (a copy), kept or not."""
        with self._lock:
            return None if self._latest is None else self._latest.copy()

    @property
    def duration_s(self) -> float | None:
        d = self.spec.get("duration_s")
        return float(d) if d is not None else None

    def reference_path(self) -> FloatArray:
        """The desired path: as given at start, else the pd columns of the telemetry."""
        if self.reference is not None and len(self.reference) >= 2:
            return self.reference
        rows, *_ = self.snapshot()
        return rows[:, INDEX["pd_x"] : INDEX["pd_x"] + 3]
