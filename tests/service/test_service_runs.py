"""Runs through the real service: the paper's fault run equals the in-process driver, faults injected
into a flying real-time run act at the step their event names, several runs fly at once, streams."""

from __future__ import annotations

import concurrent.futures
import csv
import io
import json
import statistics
import time

import httpx
import numpy as np
import pytest
from tests.service.helpers import ended, short_spec, wait_for
from websockets.sync.client import connect

from quadftc.engine.inprocess import fly
from quadftc.sim.presets import preset
from quadftc.sim.telemetry import COLUMNS, INDEX

# Wall-clock timings of the MPC solves: the only numbers two flights of one spec may not share.
TIMING_METRICS = ("mpc_solve_ms_median", "mpc_solve_ms_p99")
TIMING_COLUMNS = ("mpc_solve_ms",)
TRUE_FAULT_COLUMNS = [c for c in COLUMNS if "_true" in c]


def csv_table(text: str) -> tuple[list[str], np.ndarray]:
    rows = list(csv.reader(io.StringIO(text)))
    values = np.array([[float(x) if x else np.nan for x in r] for r in rows[1:]])
    return rows[0], values


def without_timing(table: np.ndarray) -> np.ndarray:
    keep = [i for i, c in enumerate(COLUMNS) if c not in TIMING_COLUMNS]
    return table[:, keep]


def test_paper_fault_lockstep_equals_the_in_process_driver(client):
    """The minimum contract, end to end; and GET latency measured while the run flies."""
    with concurrent.futures.ThreadPoolExecutor(1) as pool:
        reference = pool.submit(fly, preset("paper-fault"))  # flies beside the service run (2 cores)
        r = client.post("/api/runs", json={"scenario": "paper-fault", "mode": "lockstep"})
        assert r.status_code == 201, r.text
        run_id, status = r.json()["id"], r.json()["status"]
        assert status in ("created", "running")

        latencies, run = [], None
        while run is None or not ended(run):
            t0 = time.perf_counter()
            got = client.get(f"/api/runs/{run_id}")
            latencies.append(time.perf_counter() - t0)
            assert got.status_code == 200
            run = got.json()
            assert "metrics" in run
            time.sleep(0.01)
        expected = reference.result()

    assert run["status"] == "finished", run["error"]
    assert run["k"] == run["n_steps"] == expected.telemetry.n
    for key, value in expected.metrics.items():
        if key not in TIMING_METRICS:
            assert run["metrics"][key] == value, key
    assert set(run["metrics"]) == set(expected.metrics)

    got = client.get(f"/api/runs/{run_id}/telemetry", params={"format": "csv"})
    assert got.status_code == 200 and got.headers["content-type"].startswith("text/csv")
    header, table = csv_table(got.text)
    assert header == list(COLUMNS)
    np.testing.assert_array_equal(without_timing(table), without_timing(expected.telemetry.data))

    events = client.get(f"/api/runs/{run_id}/events").json()
    assert [(e["kind"], e["k"], e["source"]) for e in events] == [
        (e["kind"], e["k"], "scenario") for e in expected.events
    ]

    ms = sorted(1000 * x for x in latencies)
    p99 = ms[min(len(ms) - 1, int(0.99 * len(ms)))]
    print(
        f"\nGET /api/runs/{{id}} while a lock-step run flies: n={len(ms)} "
        f"median={statistics.median(ms):.2f} ms p99={p99:.2f} ms max={ms[-1]:.2f} ms"
    )
    assert statistics.median(ms) < 50.0


@pytest.mark.realtime
def test_a_fault_injected_now_acts_at_the_step_of_its_event(client):
    r = client.post("/api/runs", json={"spec": short_spec(4.0), "mode": "realtime", "speed": 2.0})
    assert r.status_code == 201, r.text
    run_id = r.json()["id"]
    wait_for(client, run_id, lambda run: run["k"] >= 25)

    now = client.post(
        f"/api/runs/{run_id}/faults", json={"kind": "rotor_loe", "rotor": 1, "effectiveness": 0.9, "at_s": None}
    )  # a loss the hover rides out: a larger one takes it under the ground and ends the run early
    assert now.status_code == 201, now.text
    event = now.json()
    assert event["kind"] == "rotor_loe" and event["source"] == "api"
    assert event["params"] == {"rotor": 1, "effectiveness": 0.9}
    assert 25 <= event["k"] < 200 and event["t"] == pytest.approx(event["k"] * 0.02)

    # The step of that event: computed by now, perhaps not shown. A fault asked for it takes effect
    # at the first step not computed, saying what was asked; or at it, if not computed yet; or it is
    # refused, if the service has shown that step by the time it asks.
    asked_s = round(event["k"] * 0.02, 2)
    again = client.post(
        f"/api/runs/{run_id}/faults", json={"kind": "rotor_bias", "rotor": 2, "bias_n": 0.0, "at_s": asked_s}
    )
    if again.status_code == 201:
        moved = again.json()
        assert moved["k"] >= event["k"] and moved["t"] == pytest.approx(moved["k"] * 0.02)
        assert moved["requested_t"] == (asked_s if moved["k"] > event["k"] else None)
        listed = client.get(f"/api/runs/{run_id}/events").json()
        assert [e.get("requested_t") for e in listed if e["id"] == moved["id"]] == [moved["requested_t"]]
    else:
        assert again.status_code == 422 and "in the past (the run is at" in again.text, again.text
    print(f"\na fault at a step computed ahead: {again.status_code} {again.json()}")

    later_s = round((event["k"] + 40) * 0.02, 2)
    later = client.post(f"/api/runs/{run_id}/faults", json={"kind": "clear", "at_s": later_s})
    assert later.status_code == 201, later.text
    assert later.json()["k"] == event["k"] + 40

    run = wait_for(client, run_id, ended)
    assert run["status"] == "finished", run["error"]
    # 4 s of sim time at speed 2 take at least 2 s of wall time; how much longer is the machine's
    # load (the start of the plant counts too), so the schedule is judged by the pacing report:
    # the steps after the first are paced on the wall clock, and their median lateness is small.
    assert run["ended_at"] - run["started_at"] >= 1.95
    assert run["pacing"]["steps"] >= 199
    assert run["pacing"]["late_ms_median"] < 20.0  # under one period (10 ms at speed 2) twice over
    recent = run["pacing"]["recent"]  # the last 10 s: all of this 2 s flight
    assert recent["steps"] == run["pacing"]["steps"] and recent["seconds"] == pytest.approx(recent["steps"] * 0.01)
    assert recent["late_ms_p99"] == run["pacing"]["late_ms_p99"]
    page = client.get(f"/api/runs/{run_id}/telemetry", params={"limit": 1000}).json()
    assert page["total"] == page["count"] == 200 and page["next"] is None
    rows = page["rows"]
    assert [row["k"] for row in rows] == list(range(200))

    def faulty(row):
        return any(row[c] != rows[0][c] for c in TRUE_FAULT_COLUMNS)

    # Row k is the sample at the start of step k; a fault whose event says k acts over step k
    # (quadftc.sim.faults), so rows 0..k are healthy and row k + 1 is the first it shows in.
    last_healthy = int(next(row["k"] for row in rows if faulty(row))) - 1
    assert last_healthy == event["k"]
    cleared = int(next(row["k"] for row in rows[last_healthy + 1 :] if not faulty(row))) - 1
    assert cleared == event["k"] + 40

    events = client.get(f"/api/runs/{run_id}/events").json()  # the run has ended: from the database
    kinds = [(e["kind"], e["k"]) for e in events]
    biased = [("rotor_bias", again.json()["k"])] if again.status_code == 201 else []  # a bias of 0 N: no effect
    assert kinds == [("rotor_loe", event["k"]), *biased, ("clear", event["k"] + 40)]
    assert [e["requested_t"] for e in events] == [None, *([again.json()["requested_t"]] if biased else []), None]


def test_several_runs_fly_at_once_and_list(client):
    ids = []
    for adapt in (True, False):
        r = client.post("/api/runs", json={"spec": short_spec(1.0), "controller": {"adapt": adapt}})
        assert r.status_code == 201, r.text
        ids.append(r.json()["id"])
    runs = [wait_for(client, i, ended) for i in ids]
    assert [r["status"] for r in runs] == ["finished", "finished"]
    assert runs[1]["spec"]["controller"]["adapt"] is False
    listed = {r["id"]: r for r in client.get("/api/runs").json()}
    assert set(ids) <= set(listed) and all(listed[i]["status"] == "finished" for i in ids)
    assert all(r["progress"] == 1.0 and r["sim_time_s"] == pytest.approx(1.0) for r in runs)


def test_stop_then_delete(client):
    run_id = client.post("/api/runs", json={"spec": short_spec(30.0), "mode": "realtime"}).json()["id"]
    # live metrics: every second (the first may come with the first row, when the plant took that long to start)
    live = wait_for(client, run_id, lambda run: run["metrics"] is not None and run["metrics"]["sim_time_s"] > 0)
    assert live["status"] == "running" and set(live["metrics"]) == set(fly_metrics_keys())
    assert 0 < live["metrics"]["sim_time_s"] < live["sim_time_s"] + 1e-9
    stopped = client.post(f"/api/runs/{run_id}/stop")
    assert stopped.status_code == 200 and stopped.json()["status"] == "stopped"
    k = stopped.json()["k"]
    assert 5 <= k < 1500
    assert client.get(f"/api/runs/{run_id}/telemetry").json()["total"] == k
    assert client.post(f"/api/runs/{run_id}/stop").status_code == 409
    assert client.post(f"/api/runs/{run_id}/faults", json={"kind": "clear"}).status_code == 409
    assert client.delete(f"/api/runs/{run_id}").status_code == 204
    assert client.get(f"/api/runs/{run_id}").status_code == 404
    assert client.get(f"/api/runs/{run_id}/telemetry").status_code == 404
    assert client.delete(f"/api/runs/{run_id}").status_code == 404


def test_stop_and_delete_of_a_flying_run_answer_within_half_a_second(client):
    # The plant process ends as soon as the controller stops following its state; before, it flew
    # on its watchdog's safety command and the stop waited 5 s for that process to be reaped.
    for request in ("stop", "delete"):
        run_id = client.post("/api/runs", json={"spec": short_spec(60.0), "mode": "realtime"}).json()["id"]
        wait_for(client, run_id, lambda run: run["k"] > 50)
        t0 = time.perf_counter()
        answer = client.post(f"/api/runs/{run_id}/stop") if request == "stop" else client.delete(f"/api/runs/{run_id}")
        took = time.perf_counter() - t0
        assert answer.status_code == (200 if request == "stop" else 204), answer.text
        assert took < 0.5, f"{request} took {took:.2f} s"  # the contract; about 0.1 s here
        if request == "stop":
            assert client.delete(f"/api/runs/{run_id}").status_code == 204


def fly_metrics_keys() -> list[str]:
    return list(fly(preset("hover").model_copy(update={"duration_s": 0.1})).metrics)


def test_openapi_docs_and_dashboard(client):
    assert client.get("/docs").status_code == 200
    paths = client.get("/openapi.json").json()["paths"]
    assert {
        "/api/runs",
        "/api/runs/{run_id}",
        "/api/runs/{run_id}/faults",
        "/api/runs/{run_id}/telemetry",
        "/api/runs/{run_id}/events",
        "/api/scenarios",
        "/api/plants",
    } <= set(paths)
    assert "<html" in client.get("/").text.lower()
    scenarios = {s["name"]: s for s in client.get("/api/scenarios").json()}
    assert scenarios["paper-fault"]["spec"] == preset("paper-fault").model_dump(mode="json")


def test_paging_json_and_csv(client):
    run_id = client.post("/api/runs", json={"spec": short_spec(1.0)}).json()["id"]
    wait_for(client, run_id, ended)
    first = client.get(f"/api/runs/{run_id}/telemetry", params={"start": 0, "limit": 20}).json()
    assert (first["count"], first["next"], first["total"]) == (20, 20, 50)
    rest = client.get(f"/api/runs/{run_id}/telemetry", params={"start": 40, "limit": 20}).json()
    assert [r["k"] for r in rest["rows"]] == list(range(40, 50)) and rest["next"] is None
    header, part = csv_table(
        client.get(f"/api/runs/{run_id}/telemetry", params={"format": "csv", "start": 10, "limit": 5}).text
    )
    assert header == list(COLUMNS) and part[:, INDEX["k"]].tolist() == [10, 11, 12, 13, 14]
    assert part[:, INDEX["p_z"]].tolist() == [r["p_z"] for r in first["rows"][10:15]]
    mpc = client.get(f"/api/runs/{run_id}/mpc").json()
    assert [s["k"] for s in mpc["solves"]] == list(range(0, 50, 5))
    assert mpc["summary"]["mpc_solves"] == 10


@pytest.mark.realtime
def test_live_stream_websocket_and_sse(client, service):
    run_id = client.post("/api/runs", json={"spec": short_spec(2.0), "mode": "realtime", "speed": 4.0}).json()["id"]
    ws_url = "ws" + service[len("http") :] + f"/api/runs/{run_id}/stream"
    with httpx.stream("GET", f"{service}/api/runs/{run_id}/sse", params={"every": 10}, timeout=30) as sse:
        assert sse.status_code == 200 and sse.headers["content-type"].startswith("text/event-stream")
        with connect(ws_url, open_timeout=10) as ws:
            hello = json.loads(ws.recv(timeout=10))
            assert hello["type"] == "hello" and hello["run"]["id"] == run_id
            messages = []
            for text in ws:  # the server closes the socket once the run has ended
                messages.append(json.loads(text))
        rows = [m["row"] for m in messages if m["type"] == "row"]
        ks = [r["k"] for r in rows]
        assert ks == sorted(ks) and ks[-1] == 99 and len(ks) >= 50
        assert set(rows[0]) == set(COLUMNS)
        assert messages[-1]["type"] == "status" and messages[-1]["status"] == "finished"
        assert messages[-1]["metrics"]["sim_time_s"] == pytest.approx(1.98)

        kinds, sse_ks = [], []
        for line in sse.iter_lines():
            if line.startswith("event: "):
                kinds.append(line[len("event: ") :])
            elif line.startswith("data: ") and kinds[-1] == "row":
                sse_ks.append(json.loads(line[len("data: ") :])["row"]["k"])
        assert kinds[0] == "hello" and kinds[-1] == "status"
        assert sse_ks and all(k % 10 == 0 for k in sse_ks) and sse_ks[-1] == 90
