"""Limits a user can set, each with a default: runs stored (the oldest ended pruned, or a 507), database
space, live streams per run, connections in flight; and the data kept private to the service's user."""

from __future__ import annotations

import asyncio
import socket
import stat
from pathlib import Path
from urllib.parse import urlsplit

import httpx
import pytest
import websockets
from tests.service.helpers import ended, running_server, short_spec, wait_for


def _flown(client: httpx.Client, duration_s: float = 0.2) -> str:
    r = client.post("/api/runs", json={"spec": short_spec(duration_s)})
    assert r.status_code == 201, r.text
    run = wait_for(client, r.json()["id"], ended)
    assert run["status"] == "finished", run["error"]
    return run["id"]


def test_the_oldest_ended_run_is_pruned_at_the_run_limit(tmp_path):
    with (
        running_server(tmp_path, max_stored_runs=3, engine="inproc") as (url, _),
        httpx.Client(base_url=url, timeout=60) as c,
    ):
        ids = [_flown(c) for _ in range(3)]
        newest = _flown(c)
        listed = [r["id"] for r in c.get("/api/runs").json()]
        assert listed == [*ids[1:], newest]
        assert c.get(f"/api/runs/{ids[0]}").status_code == 404


def test_without_pruning_a_run_past_the_limit_is_a_507_with_the_reason(tmp_path):
    with (
        running_server(tmp_path, max_stored_runs=2, prune_oldest_runs=False, engine="inproc") as (url, _),
        httpx.Client(base_url=url, timeout=60) as c,
    ):
        ids = [_flown(c) for _ in range(2)]
        r = c.post("/api/runs", json={"spec": short_spec(0.2)})
        assert r.status_code == 507, r.text
        assert "max_stored_runs" in r.json()["detail"] and "delete" in r.json()["detail"]
        assert [x["id"] for x in c.get("/api/runs").json()] == ids
        assert c.delete(f"/api/runs/{ids[0]}").status_code == 204
        assert c.post("/api/runs", json={"spec": short_spec(0.2)}).status_code == 201


def _stopped_at_the_limit(c: httpx.Client, run_id: str) -> dict:
    run = wait_for(c, run_id, ended)
    assert run["status"] == "stopped", run
    assert "storage limit" in run["error"] and "max_stored_bytes" in run["error"], run["error"]
    assert 0 < run["k"] < run["n_steps"], run  # stopped as it passed the limit, its rows so far kept
    return run


def test_database_space_is_bounded_while_a_run_grows(tmp_path):
    # a 20 s hover stores 1000 rows (50 Hz) of 64 float64 columns, about 512 KiB: past a 256 KiB
    # limit it is stopped on the way, and the next run is refused
    with (
        running_server(tmp_path, max_stored_bytes=256 * 1024, prune_oldest_runs=False, engine="inproc") as (url, _),
        httpx.Client(base_url=url, timeout=60) as c,
    ):
        _stopped_at_the_limit(c, c.post("/api/runs", json={"spec": short_spec(20.0)}).json()["id"])
        r = c.post("/api/runs", json={"spec": short_spec(0.2)})
        assert r.status_code == 507, r.text
        assert "max_stored_bytes" in r.json()["detail"]


def test_a_growing_run_prunes_the_oldest_ended_run_before_it_is_stopped(tmp_path):
    with (
        running_server(tmp_path, max_stored_bytes=256 * 1024, engine="inproc") as (url, _),
        httpx.Client(base_url=url, timeout=60) as c,
    ):
        oldest = _flown(c)
        _stopped_at_the_limit(c, c.post("/api/runs", json={"spec": short_spec(20.0)}).json()["id"])
        assert c.get(f"/api/runs/{oldest}").status_code == 404


def test_a_run_serves_a_bounded_number_of_streams(tmp_path):
    with running_server(tmp_path, max_stream_subscribers=2) as (url, _), httpx.Client(base_url=url, timeout=60) as c:
        run_id = c.post("/api/runs", json={"spec": short_spec(60.0), "mode": "realtime"}).json()["id"]
        ws_url = "ws" + url[len("http") :] + f"/api/runs/{run_id}/stream"

        async def scenario() -> None:
            async with websockets.connect(ws_url) as a, websockets.connect(ws_url) as b:
                assert '"hello"' in await a.recv() and '"hello"' in await b.recv()
                with pytest.raises(websockets.exceptions.InvalidStatus):
                    async with websockets.connect(ws_url):
                        pass
                sse = await asyncio.to_thread(httpx.get, f"{url}/api/runs/{run_id}/sse", timeout=30)
                assert sse.status_code == 429 and "max_stream_subscribers" in sse.json()["detail"]
            # both closed: their places are free again
            for _ in range(50):
                try:
                    async with websockets.connect(ws_url) as again:
                        assert '"hello"' in await again.recv()
                        return
                except websockets.exceptions.InvalidStatus:
                    await asyncio.sleep(0.1)  # the server has not yet seen the close
            raise AssertionError("a stream place was not given back")

        try:
            asyncio.run(scenario())
        finally:
            c.post(f"/api/runs/{run_id}/stop")


def test_requests_in_flight_are_bounded(tmp_path):
    with running_server(tmp_path, max_concurrency=8) as (url, _):
        parts = urlsplit(url)
        idle = [socket.create_connection((parts.hostname, parts.port)) for _ in range(8)]
        try:
            r = httpx.get(f"{url}/api/health")
            assert r.status_code == 503
        finally:
            for s in idle:
                s.close()
        for _ in range(50):
            if httpx.get(f"{url}/api/health").status_code == 200:
                break
            asyncio.run(asyncio.sleep(0.05))
        else:
            raise AssertionError("the service did not serve again once the connections closed")


def _mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


def test_the_data_folder_and_its_files_are_private(tmp_path):
    data = tmp_path / "fresh" / "data"
    with running_server(data) as (url, _), httpx.Client(base_url=url, timeout=60) as c:
        _flown(c)
        assert _mode(data) == 0o700
        files = sorted(p for p in data.iterdir() if p.is_file())
        assert {p.name for p in files} >= {"quadftc.sqlite3", "quadftc.lock", "quadftc.sqlite3-wal"}
        for p in files:
            assert _mode(p) == 0o600, (p.name, oct(_mode(p)))
