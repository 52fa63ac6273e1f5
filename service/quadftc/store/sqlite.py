"""The service's embedded database: one SQLite file in WAL mode in the data directory.

Writes go through one writer thread (the single owner of the write connection), in the order they
were submitted; each submitted operation is its own transaction, so what a run worker handed over
is on disk once its future resolves. Reads open one connection per reading thread (WAL lets them
run beside the writer).

Telemetry rows are stored as little-endian float64 blobs, one per inner step, with the run's column
names kept beside the run: a blob decodes bit for bit, and a run recorded before COLUMNS grew still
decodes by name (missing columns read as NaN).
"""

from __future__ import annotations

import fcntl
import json
import logging
import math
import os
import queue
import sqlite3
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from quadftc.sim.core import LIVE_STATUSES, RunStatus
from quadftc.sim.telemetry import COLUMNS

log = logging.getLogger(__name__)

SCHEMA_VERSION = 1
RESTART_REASON = "service restarted"

_SCHEMA = """
CREATE TABLE IF NOT EXISTS runs (
    id          TEXT PRIMARY KEY,
    name        TEXT NOT NULL,
    status      TEXT NOT NULL,
    mode        TEXT NOT NULL,
    speed       REAL NOT NULL,
    plant_id    TEXT NOT NULL,
    spec        TEXT NOT NULL,            -- the ScenarioSpec flown, JSON
    request     TEXT NOT NULL,            -- the create request as received, JSON
    columns     TEXT NOT NULL,            -- telemetry column names of the row blobs, JSON list
    dt          REAL,
    n_steps     INTEGER,
    k           INTEGER NOT NULL DEFAULT 0,
    created_at  REAL NOT NULL,            -- wall clock, Unix seconds
    started_at  REAL,
    ended_at    REAL,
    metrics     TEXT,                     -- JSON, the metrics keys of quadftc.sim.metrics
    error       TEXT,
    pacing      TEXT                      -- JSON, real-time runs: lateness against the wall clock
);
CREATE TABLE IF NOT EXISTS events (
    run_id      TEXT NOT NULL REFERENCES runs(id) ON DELETE CASCADE,
    id          INTEGER NOT NULL,         -- position in the run's event list
    kind        TEXT NOT NULL,
    k           INTEGER NOT NULL,         -- the step at which it takes effect
    t           REAL NOT NULL,            -- k * dt [s]
    params      TEXT NOT NULL,            -- JSON
    source      TEXT NOT NULL,            -- scenario | api | engine | service
    created_at  REAL NOT NULL,
    requested_t REAL,                     -- a fault's at_s when it took effect later (t); NULL otherwise
    PRIMARY KEY (run_id, id)
) WITHOUT ROWID;
CREATE TABLE IF NOT EXISTS telemetry (
    run_id      TEXT NOT NULL REFERENCES runs(id) ON DELETE CASCADE,
    k           INTEGER NOT NULL,
    t           REAL NOT NULL,
    row         BLOB NOT NULL,            -- float64 little-endian, in the run's column order
    PRIMARY KEY (run_id, k)
) WITHOUT ROWID;
CREATE TABLE IF NOT EXISTS plants (
    id          TEXT PRIMARY KEY,
    name        TEXT NOT NULL,
    filename    TEXT NOT NULL,            -- relative to the data directory
    mapping     TEXT,                     -- JSON object or NULL
    info        TEXT NOT NULL,            -- JSON: model name, FMI version, sha256, size
    created_at  REAL NOT NULL
);
"""

_RUN_FIELDS = (
    "id",
    "name",
    "status",
    "mode",
    "speed",
    "plant_id",
    "spec",
    "request",
    "columns",
    "dt",
    "n_steps",
    "k",
    "created_at",
    "started_at",
    "ended_at",
    "metrics",
    "error",
    "pacing",
)
_JSON_RUN_FIELDS = ("spec", "request", "columns", "metrics", "pacing")
# Columns added to a table after a database was first made (still schema version 1): added at open.
_ADDED_COLUMNS = {"runs": (("pacing", "TEXT"),), "events": (("requested_t", "REAL"),)}
_INSERT_EVENT = (
    "INSERT INTO events (run_id, id, kind, k, t, params, source, created_at, requested_t) "
    "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)"
)


def _event_record(row: sqlite3.Row) -> dict:
    """An event as the run kept it: `requested_t` only where a fault took effect later than asked."""
    event = {**dict(row), "params": json.loads(row["params"])}
    if event["requested_t"] is None:
        del event["requested_t"]
    return event


class StoreClosed(RuntimeError):
    """A write was submitted after the store was closed."""


def finite_json(value: Any) -> Any:
    """`value` with every NaN or infinity replaced by None (JSON has neither)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: finite_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite_json(v) for v in value]
    return value


def _dumps(value: Any) -> str:
    return json.dumps(finite_json(value), allow_nan=False)


def private_folder(folder: Path) -> None:
    """The data folder, made readable by the service's user only (0700) when it is made here; an
    existing one open to others is only warned about (it may be a folder the user shares on purpose)."""
    if not folder.exists():
        folder.parent.mkdir(parents=True, exist_ok=True)
        folder.mkdir(mode=0o700, exist_ok=True)
    elif folder.stat().st_mode & 0o077:
        log.warning("the data folder %s can be read by other users (chmod 700 it to keep runs private)", folder)


def _connect(path: Path | str) -> sqlite3.Connection:
    """A connection to a file path, or to a `file:` URI (the read-only mode)."""
    uri = isinstance(path, str) and path.startswith("file:")
    conn = sqlite3.connect(path, timeout=30.0, check_same_thread=False, isolation_level=None, uri=uri)
    conn.row_factory = sqlite3.Row
    conn.execute("PRAGMA foreign_keys = ON")
    conn.execute("PRAGMA busy_timeout = 30000")
    return conn


class InUse(RuntimeError):
    """The database is held by another quadftc service."""


def _take_lock(path: Path) -> TextIO:
    """The service's exclusive lock of the database at `path`, held while the file stays open."""
    fd = os.open(path.with_suffix(".lock"), os.O_RDWR | os.O_CREAT, 0o600)
    lock_file = os.fdopen(fd, "a+")
    try:
        fcntl.flock(lock_file, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        lock_file.close()
        raise InUse(f"the data directory {path.parent} is in use by another quadftc service") from None
    return lock_file


class Store:
    """The service's database. `read_only` opens one a running service may hold (for exports):
    no lock, no writer, no schema changes, and a missing file is an error rather than a new one."""

    def __init__(self, path: str | Path, read_only: bool = False):
        self.path = Path(path)
        self.read_only = read_only
        self._queue: queue.Queue = queue.Queue()
        self._writer: threading.Thread | None = None
        self._closed = threading.Event()
        self._local = threading.local()
        self._readers: list[sqlite3.Connection] = []
        self._readers_lock = threading.Lock()
        self.recovered: list[str] = []  # run ids marked failed at open
        self._lock_file: TextIO | None = None  # held from open() to close()

    # -- life cycle ---------------------------------------------------------------------------

    def open(self) -> None:
        if self.read_only:
            if not self.path.is_file():
                raise FileNotFoundError(f"no quadftc database in {self.path.parent}")
            return
        private_folder(self.path.parent)
        self._hold_lock()
        if not self.path.exists():  # SQLite gives its -wal and -shm files the database file's mode
            os.close(os.open(self.path, os.O_WRONLY | os.O_CREAT, 0o600))
        conn = _connect(self.path)
        mode = conn.execute("PRAGMA journal_mode = WAL").fetchone()[0]
        if mode.lower() != "wal":
            raise RuntimeError(f"SQLite at {self.path} refused WAL mode (got {mode!r})")
        conn.execute("PRAGMA synchronous = NORMAL")  # WAL + NORMAL: a crash loses no committed transaction's rows
        version = conn.execute("PRAGMA user_version").fetchone()[0]
        if version not in (0, SCHEMA_VERSION):
            conn.close()
            raise RuntimeError(f"{self.path}: database schema version {version}, this service knows {SCHEMA_VERSION}")
        conn.executescript(_SCHEMA)
        for table, columns in _ADDED_COLUMNS.items():
            have = {row[1] for row in conn.execute(f"PRAGMA table_info({table})")}
            for name, kind in columns:
                if name not in have:
                    conn.execute(f"ALTER TABLE {table} ADD COLUMN {name} {kind}")
        conn.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")
        self.recovered = self._recover(conn)
        self._writer = threading.Thread(target=self._write_loop, args=(conn,), name="quadftc-store-writer", daemon=True)
        self._writer.start()

    def close(self) -> None:
        """Write everything submitted so far, then close every connection."""
        if self._closed.is_set() or (self._writer is None and not self.read_only):
            return
        self._closed.set()
        if self._writer is not None:
            self._queue.put(None)
            self._writer.join()
        with self._readers_lock:
            for conn in self._readers:
                conn.close()
            self._readers.clear()
        if self._lock_file is not None:
            self._lock_file.close()  # releases the lock

    def _hold_lock(self) -> None:
        """One service per database: a second one would mark the first one's live runs failed."""
        self._lock_file = _take_lock(self.path)

    @staticmethod
    def check_free(path: Path) -> None:
        """InUse if another service holds the database at `path` now (a check before starting one)."""
        if path.with_suffix(".lock").exists():
            _take_lock(path).close()

    @staticmethod
    def _recover(conn: sqlite3.Connection) -> list[str]:
        """Runs a previous service left live did not end cleanly: mark them failed, keep their data."""
        now = time.time()
        ids = [r[0] for r in conn.execute("SELECT id FROM runs WHERE status IN (?, ?)", LIVE_STATUSES)]
        conn.execute("BEGIN")
        for run_id in ids:
            last_k = conn.execute("SELECT MAX(k) FROM telemetry WHERE run_id = ?", (run_id,)).fetchone()[0]
            k = 0 if last_k is None else last_k + 1
            dt = conn.execute("SELECT dt FROM runs WHERE id = ?", (run_id,)).fetchone()[0] or 0.0
            next_id = conn.execute(
                "SELECT COALESCE(MAX(id) + 1, 0) FROM events WHERE run_id = ?", (run_id,)
            ).fetchone()[0]
            conn.execute(
                "UPDATE runs SET status = ?, error = ?, ended_at = ?, k = ? WHERE id = ?",
                (RunStatus.failed.value, RESTART_REASON, now, k, run_id),
            )
            conn.execute(
                _INSERT_EVENT,
                (run_id, next_id, "run_failed", k, k * dt, _dumps({"reason": RESTART_REASON}), "service", now, None),
            )
        conn.execute("COMMIT")
        if ids:
            log.warning("marked %d run(s) left live by a previous service as failed: %s", len(ids), ", ".join(ids))
        return ids

    # -- the writer ---------------------------------------------------------------------------

    def _write_loop(self, conn: sqlite3.Connection) -> None:
        try:
            while True:
                item = self._queue.get()
                if item is None:
                    break
                op, future = item
                if not future.set_running_or_notify_cancel():
                    continue
                try:
                    conn.execute("BEGIN IMMEDIATE")
                    result = op(conn)
                    conn.execute("COMMIT")
                except BaseException as exc:  # handed to whoever waits on the future, and logged
                    if conn.in_transaction:
                        conn.execute("ROLLBACK")
                    log.exception("store write failed")
                    future.set_exception(exc)
                else:
                    future.set_result(result)
        finally:
            conn.execute("PRAGMA wal_checkpoint(TRUNCATE)")
            conn.close()

    def _submit(self, op: Callable[[sqlite3.Connection], Any]) -> Future:
        if self._closed.is_set() or self.read_only:
            raise StoreClosed(f"store {self.path} is closed" if self._closed.is_set() else "store opened read-only")
        future: Future = Future()
        self._queue.put((op, future))
        return future

    # -- writes -------------------------------------------------------------------------------

    def insert_run(self, record: dict) -> Future:
        row = dict(record)
        for name in _JSON_RUN_FIELDS:
            if name in row and row[name] is not None:
                row[name] = _dumps(row[name])
        names = [n for n in _RUN_FIELDS if n in row]
        sql = f"INSERT INTO runs ({', '.join(names)}) VALUES ({', '.join('?' for _ in names)})"
        values = tuple(row[n] for n in names)
        return self._submit(lambda conn: conn.execute(sql, values))

    def update_run(self, run_id: str, **fields) -> Future:
        unknown = set(fields) - set(_RUN_FIELDS) - {"id"}
        if unknown:
            raise KeyError(f"not a run field: {', '.join(sorted(unknown))}")
        values = [_dumps(v) if n in _JSON_RUN_FIELDS and v is not None else v for n, v in fields.items()]
        sql = f"UPDATE runs SET {', '.join(f'{n} = ?' for n in fields)} WHERE id = ?"
        return self._submit(lambda conn: conn.execute(sql, (*values, run_id)))

    def insert_rows(self, run_id: str, rows: np.ndarray) -> Future:
        """Telemetry rows, shape (n, len(COLUMNS)), columns 0 and 1 being k and t."""
        rows = np.ascontiguousarray(rows, dtype="<f8")
        values = [(run_id, int(r[0]), float(r[1]), r.tobytes()) for r in rows]
        return self._submit(
            lambda conn: conn.executemany("INSERT INTO telemetry (run_id, k, t, row) VALUES (?, ?, ?, ?)", values)
        )

    def insert_events(self, run_id: str, events: list[dict]) -> Future:
        values = [
            (
                run_id,
                e["id"],
                e["kind"],
                e["k"],
                e["t"],
                _dumps(e["params"]),
                e["source"],
                e["created_at"],
                e.get("requested_t"),
            )
            for e in events
        ]
        return self._submit(lambda conn: conn.executemany(_INSERT_EVENT, values))

    def delete_run(self, run_id: str) -> Future:
        return self._submit(lambda conn: conn.execute("DELETE FROM runs WHERE id = ?", (run_id,)).rowcount)

    def insert_plant(self, record: dict) -> Future:
        values = (
            record["id"],
            record["name"],
            record["filename"],
            None if record.get("mapping") is None else _dumps(record["mapping"]),
            _dumps(record["info"]),
            record["created_at"],
        )
        return self._submit(
            lambda conn: conn.execute(
                "INSERT INTO plants (id, name, filename, mapping, info, created_at) VALUES (?, ?, ?, ?, ?, ?)", values
            )
        )

    def update_plant_info(self, plant_id: str, info: dict) -> Future:
        return self._submit(
            lambda conn: conn.execute("UPDATE plants SET info = ? WHERE id = ?", (_dumps(info), plant_id)).rowcount
        )

    def delete_plant(self, plant_id: str) -> Future:
        return self._submit(lambda conn: conn.execute("DELETE FROM plants WHERE id = ?", (plant_id,)).rowcount)

    # -- reads --------------------------------------------------------------------------------

    def _reader(self) -> sqlite3.Connection:
        conn = getattr(self._local, "conn", None)
        if conn is None:
            if self._closed.is_set():
                raise StoreClosed(f"store {self.path} is closed")
            conn = _connect(self.path.resolve().as_uri() + "?mode=ro" if self.read_only else self.path)
            conn.execute("PRAGMA query_only = ON")
            self._local.conn = conn
            with self._readers_lock:
                self._readers.append(conn)
        return conn

    @staticmethod
    def _run_record(row: sqlite3.Row) -> dict:
        record = dict(row)
        for name in _JSON_RUN_FIELDS:
            if record.get(name) is not None:
                record[name] = json.loads(record[name])
        return record

    def get_run(self, run_id: str) -> dict | None:
        row = self._reader().execute("SELECT * FROM runs WHERE id = ?", (run_id,)).fetchone()
        return None if row is None else self._run_record(row)

    def list_runs(self) -> list[dict]:
        rows = self._reader().execute("SELECT * FROM runs ORDER BY created_at, id").fetchall()
        return [self._run_record(r) for r in rows]

    def count_runs(self) -> int:
        return self._reader().execute("SELECT COUNT(*) FROM runs").fetchone()[0]

    def used_bytes(self) -> int:
        """Database space in use: its pages less the free ones (a deleted run's pages are reused, so the
        file itself does not shrink)."""
        conn = self._reader()
        pages = conn.execute("PRAGMA page_count").fetchone()[0] - conn.execute("PRAGMA freelist_count").fetchone()[0]
        return pages * conn.execute("PRAGMA page_size").fetchone()[0]

    def oldest_ended_runs(self, limit: int) -> list[str]:
        """The ids of the `limit` runs that ended first (oldest created first)."""
        rows = self._reader().execute(
            f"SELECT id FROM runs WHERE status NOT IN ({', '.join('?' for _ in LIVE_STATUSES)}) "
            "ORDER BY created_at, id LIMIT ?",
            (*LIVE_STATUSES, limit),
        )
        return [r[0] for r in rows]

    def count_rows(self, run_id: str) -> int:
        return self._reader().execute("SELECT COUNT(*) FROM telemetry WHERE run_id = ?", (run_id,)).fetchone()[0]

    def rows(self, run_id: str, columns: list[str], start: int = 0, stop: int | None = None) -> np.ndarray:
        """Telemetry rows with k in [start, stop), in the order of today's COLUMNS, shape (n, len(COLUMNS))."""
        stop = 2**62 if stop is None else stop
        blobs = [
            r[0]
            for r in self._reader().execute(
                "SELECT row FROM telemetry WHERE run_id = ? AND k >= ? AND k < ? ORDER BY k", (run_id, start, stop)
            )
        ]
        stored = np.frombuffer(b"".join(blobs), dtype="<f8").reshape(len(blobs), len(columns))
        if tuple(columns) == COLUMNS:
            return stored.astype(np.float64, copy=True)
        out = np.full((len(blobs), len(COLUMNS)), np.nan)
        where = {name: i for i, name in enumerate(columns)}
        for j, name in enumerate(COLUMNS):
            if name in where:
                out[:, j] = stored[:, where[name]]
        return out

    def events(self, run_id: str, start: int = 0, limit: int | None = None) -> list[dict]:
        rows = (
            self._reader()
            .execute(
                "SELECT id, kind, k, t, params, source, created_at, requested_t FROM events "
                "WHERE run_id = ? AND id >= ? ORDER BY id LIMIT ?",
                (run_id, start, -1 if limit is None else limit),
            )
            .fetchall()
        )
        return [_event_record(r) for r in rows]

    def list_plants(self) -> list[dict]:
        rows = self._reader().execute("SELECT * FROM plants ORDER BY created_at, id").fetchall()
        return [self._plant_record(r) for r in rows]

    def get_plant(self, plant_id: str) -> dict | None:
        row = self._reader().execute("SELECT * FROM plants WHERE id = ?", (plant_id,)).fetchone()
        return None if row is None else self._plant_record(row)

    @staticmethod
    def _plant_record(row: sqlite3.Row) -> dict:
        record = dict(row)
        record["mapping"] = None if record["mapping"] is None else json.loads(record["mapping"])
        record["info"] = json.loads(record["info"])
        return record
