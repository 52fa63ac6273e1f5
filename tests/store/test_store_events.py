"""The store's events table on a real SQLite file: a fault's `requested_t` kept where it took
effect later than asked (and only there), in a new database and in one an older service made
without that column."""

from __future__ import annotations

import sqlite3

from quadftc.store import sqlite as store_sqlite
from quadftc.store.sqlite import Store

RUN = {
    "id": "r1",
    "name": "run",
    "status": "running",
    "mode": "realtime",
    "speed": 1.0,
    "plant_id": "builtin",
    "spec": {},
    "request": {},
    "columns": ["k", "t"],
    "created_at": 0.0,
}


def event(i: int, **extra) -> dict:
    base = {"id": i, "kind": "rotor_loe", "k": 40 + i, "t": 0.02 * (40 + i), "params": {"rotor": 1}}
    return {**base, "source": "api", "created_at": 1.0, **extra}


def write_and_read(path) -> list[dict]:
    store = Store(path)
    store.open()
    try:
        store.insert_run(RUN).result()
        store.insert_events("r1", [event(0), event(1, requested_t=0.62)]).result()
        return store.events("r1")
    finally:
        store.close()


def test_requested_t_is_kept_only_where_a_fault_took_effect_later(tmp_path):
    got = write_and_read(tmp_path / "quadftc.sqlite3")
    assert [e["id"] for e in got] == [0, 1]
    assert "requested_t" not in got[0]
    assert got[1]["requested_t"] == 0.62  # a REAL round-trips exactly


def test_a_database_without_the_column_gets_it_at_open(tmp_path):
    path = tmp_path / "quadftc.sqlite3"
    old_schema = "\n".join(line for line in store_sqlite._SCHEMA.splitlines() if "requested_t" not in line)
    conn = sqlite3.connect(path)
    conn.executescript(old_schema)
    conn.execute(f"PRAGMA user_version = {store_sqlite.SCHEMA_VERSION}")
    conn.close()
    assert "requested_t" not in {row[1] for row in sqlite3.connect(path).execute("PRAGMA table_info(events)")}
    got = write_and_read(path)
    assert "requested_t" not in got[0] and got[1]["requested_t"] == 0.62
