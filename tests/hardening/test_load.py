"""A bounded load test: several real-time runs fly while client threads hammer the API (run records,
telemetry pages, events, fault injection). Every request is answered, the runs keep their wall-clock
schedule, and every row is recorded. Localhost only; bounded in requests and in time; it stops by
itself. (`quadftc bench http` has the bigger version.)

The service is a `quadftc serve` of its own, as the dashboards hammering a real one are other
processes: client threads in the service's interpreter would take turns with its control loops,
and the test would measure its own clients (that way it saw bursts of 100-400 ms late steps)."""

from __future__ import annotations

import random
import signal
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import httpx
import pytest
from tests.service.helpers import TOKEN, end_process, ended, short_spec, start_cli_server, wait_for

from quadftc.bench.stalls import StallMonitor, excused_steps

pytestmark = [pytest.mark.slow, pytest.mark.realtime]

AUTH = {"Authorization": f"Bearer {TOKEN}"}
RUNS = 3
FLIGHT_S = 10.0
MAX_REQUESTS = 1500
CLIENTS = 4
RATE_HZ = 30  # per client: ~120 requests/s in all, a crowd of dashboards (the bench also goes unthrottled)


def hammer(url: str, run_ids: list[str], until: float, seed: int, counts: dict, lock: threading.Lock) -> list[str]:
    """One client: a seeded mix of reads and fault injections until `until` or its share of requests."""
    rng = random.Random(seed)
    problems = []
    start = time.monotonic()
    with httpx.Client(base_url=url, headers=AUTH, timeout=30) as c:
        for i in range(MAX_REQUESTS // CLIENTS):
            ahead = start + i / RATE_HZ - time.monotonic()  # a request schedule, not a synchronisation
            if ahead > 0:
                time.sleep(ahead)
            if time.monotonic() > until:
                break
            run_id = rng.choice(run_ids)
            roll = rng.random()
            if roll < 0.35:
                what, r = "run", c.get(f"/api/runs/{run_id}")
                ok = r.status_code == 200
            elif roll < 0.7:
                what, r = (
                    "telemetry",
                    c.get(f"/api/runs/{run_id}/telemetry", params={"start": rng.randrange(0, 400), "limit": 100}),
                )
                ok = r.status_code == 200 and r.json()["count"] <= 100
            elif roll < 0.8:
                what, r = "events", c.get(f"/api/runs/{run_id}/events")
                ok = r.status_code == 200
            elif roll < 0.9:
                what, r = "list", c.get("/api/runs")
                ok = r.status_code == 200
            else:  # a small loss of effectiveness "now": the controller copes; 409 once a run ended
                what, r = (
                    "fault",
                    c.post(
                        f"/api/runs/{run_id}/faults",
                        json={"kind": "rotor_loe", "rotor": rng.randint(1, 4), "effectiveness": rng.uniform(0.97, 1.0)},
                    ),
                )
                ok = r.status_code in (201, 409)
            with lock:
                counts[what] = counts.get(what, 0) + 1
            if not ok:
                problems.append(f"{what} {r.status_code}: {r.text[:200]}")
    return problems


def _fly_under_load(url: str):
    """Start the runs, hammer the API while they fly, and wait for them to end."""
    with httpx.Client(base_url=url, headers=AUTH, timeout=60) as c:
        run_ids = [
            c.post("/api/runs", json={"spec": short_spec(FLIGHT_S), "mode": "realtime"}).json()["id"]
            for _ in range(RUNS)
        ]
        # the machine's own stalls, from a process of its own (normal priority: on a machine shared
        # with other work it sees that work's load too, which the runs suffer alike)
        monitor = StallMonitor(FLIGHT_S + 2.0, first_in_line=False)  # covers the flights from (about) their start
        for run_id in run_ids:
            wait_for(c, run_id, lambda r: r["k"] > 0, timeout=60)  # flying (plant processes started)
        counts: dict[str, int] = {}
        lock = threading.Lock()
        until = time.monotonic() + FLIGHT_S - 2.0  # within the flights
        t0 = time.monotonic()
        with ThreadPoolExecutor(CLIENTS) as pool:
            results = list(pool.map(lambda s: hammer(url, run_ids, until, s, counts, lock), range(CLIENTS)))
        hammered_s = time.monotonic() - t0
        runs = [wait_for(c, run_id, ended, timeout=60) for run_id in run_ids]
        totals = [c.get(f"/api/runs/{run_id}/telemetry").json()["total"] for run_id in run_ids]
    return runs, totals, results, counts, hammered_s, monitor


def test_runs_keep_their_deadlines_and_every_request_is_answered_under_load(tmp_path):
    proc, url = start_cli_server(tmp_path, "--no-view", token=TOKEN)
    try:
        runs, totals, results, counts, hammered_s, monitor = _fly_under_load(url)
    finally:
        assert end_process(proc) in (0, -signal.SIGTERM)  # uvicorn re-raises the signal it shut down on
    stalls = monitor.result()
    excused = excused_steps(stalls["gaps_ms"])

    problems = [p for r in results for p in r]
    n = sum(counts.values())
    print(
        f"{n} requests in {hammered_s:.1f} s {counts}; missed deadlines "
        f"{[r['pacing']['missed'] for r in runs]}, late p99 ms "
        f"{[round(r['pacing']['late_ms_p99'], 2) for r in runs]}; machine stalls {stalls['gaps_ms']}"
    )
    assert not problems, problems[:10]  # every request answered as documented, none lost
    assert n >= 200, counts  # it did load the service (a few hundred requests in ~8 s at least)
    assert hammered_s < FLIGHT_S + 30, hammered_s  # bounded: it stopped by itself
    for run, total in zip(runs, totals):
        assert run["status"] == "finished", run["error"]
        assert total == run["n_steps"] == run["k"] == 500  # every row recorded
        m = run["pacing"]
        assert m["steps"] == 499  # every step after the first (which starts the clock)
        # Deadlines: a step misses its deadline when its row comes after the next step was due.
        # Bound: 5 % of the steps, plus the steps the machine's own stalls (measured beside the
        # runs, in another process) make late. An overloaded service is far past it: it falls
        # behind for good, every later step late too.
        assert m["missed"] <= 25 + excused, (m, stalls["gaps_ms"])
        assert m["late_ms_median"] < 20.0, m  # the typical step is on time
