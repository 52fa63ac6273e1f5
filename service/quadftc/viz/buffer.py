"""Per-run buffers: the latest-value hand-over between the service's threads and the view's thread.

Writers (the service's run threads, through FlightView.on_row / on_event) only copy a row into a
preallocated array under a short lock. The view's thread takes a snapshot `(array, n)` under the same
lock and reads rows [0, n) without it: a writer never rewrites a filled row, and when the array is
full it copies into a new, larger one, so the snapshot's array stays valid and unchanged below n.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field

import numpy as np

from quadftc.sim.telemetry import COLUMNS, INDEX
from quadftc.viz.events import event_key

N_COLUMNS = len(COLUMNS)


@dataclass
class RunBuffer:
    run_id: str
    spec: dict = field(default_factory=dict)
    reference: np.ndarray | None = None  # (n, 3) desired path [m]
    status: str = "running"
    n_steps: int | None = None  # rows the whole run will have, when known
    capacity: int = 1024

    def __post_init__(self):
        self._lock = threading.Lock()
        self._rows = np.full((max(int(self.capacity), 16), N_COLUMNS), np.nan)
        self._n = 0
        self._events: list[dict] = []
        self._event_keys: set[tuple] = set()
        self.version = 0  # bumped on every change other than a row (events, status), for the view

    @classmethod
    def from_telemetry(
        cls,
        run_id: str,
        rows: np.ndarray,
        status: str = "finished",
        spec: dict | None = None,
        events: list[dict] | None = None,
    ) -> RunBuffer:
        rows = np.asarray(rows, dtype=float)
        if rows.ndim != 2 or rows.shape[1] != N_COLUMNS:
            raise ValueError(f"telemetry must have shape (n, {N_COLUMNS}), got {rows.shape}")
        buf = cls(run_id, spec=dict(spec or {}), status=status, capacity=len(rows) + 1)
        buf._rows[: len(rows)] = rows
        buf._n = len(rows)
        for e in events or ():
            buf.add_event(e)
        return buf

    # -- writers (any thread) ------------------------------------------------------------------
    def append(self, row: np.ndarray) -> None:
        with self._lock:
            n = self._n
            if n == self._rows.shape[0]:
                grown = np.full((2 * n, N_COLUMNS), np.nan)
                grown[:n] = self._rows
                self._rows = grown  # readers holding the old array keep a valid, frozen copy
            self._rows[n] = row
            self._n = n + 1

    def add_event(self, event: dict) -> bool:
        """Record an event once (duplicates by kind, step and params are ignored); True if new."""
        key = event_key(event)
        with self._lock:
            if key in self._event_keys:
                return False
            self._event_keys.add(key)
            self._events.append(dict(event))
            self.version += 1
            return True

    def set_status(self, status: str) -> None:
        with self._lock:
            self.status = str(status)
            self.version += 1

    # -- readers (the view's thread) -----------------------------------------------------------
    def snapshot(self) -> tuple[np.ndarray, list[dict], str, int]:
        """(rows (n, C) valid up to n, events, status, version), consistent with each other."""
        with self._lock:
            return self._rows[: self._n], list(self._events), self.status, self.version

    @property
    def n(self) -> int:
        return self._n

    def latest(self) -> np.ndarray | None:
        with self._lock:
            return None if self._n == 0 else self._rows[self._n - 1].copy()

    @property
    def duration_s(self) -> float | None:
        d = self.spec.get("duration_s")
        return float(d) if d is not None else None

    def reference_path(self) -> np.ndarray:
        """The desired path: as given at start, else the pd columns of the telemetry."""
        if self.reference is not None and len(self.reference) >= 2:
            return self.reference
        rows, *_ = self.snapshot()
        return rows[:, INDEX["pd_x"] : INDEX["pd_x"] + 3]
