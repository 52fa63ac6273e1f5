"""HTTP latency of GET /api/runs/{id} while a lock-step run flies, measured from another process.

    python -m tests.service.bench_latency [--requests 1000] [--duration 300]    (from the repository root)

Starts `quadftc serve --port 0` (a fresh data directory), measures an idle baseline, then starts the
paper's fault scenario in lock-step mode with a longer duration (so it flies during the whole
measurement) and issues sequential GETs of that run. Prints median, p99 and max in ms as JSON.
Not a pytest test (no test_ prefix): numbers depend on the machine and what else runs on it.
"""

from __future__ import annotations

import argparse
import json
import signal
import statistics
import sys
import tempfile
import time
from pathlib import Path

import httpx
from tests.service.helpers import end_process, start_cli_server


def sample(c: httpx.Client, path: str, n: int, while_running: str | None = None) -> list[float]:
    out = []
    for _ in range(n):
        t0 = time.perf_counter()
        r = c.get(path)
        out.append(1000 * (time.perf_counter() - t0))
        r.raise_for_status()
        if while_running and r.json()["status"] not in ("created", "running"):
            break
    return out


def summary(ms: list[float]) -> dict:
    ms = sorted(ms)
    return {
        "n": len(ms),
        "median_ms": round(statistics.median(ms), 3),
        "p99_ms": round(ms[min(len(ms) - 1, int(0.99 * len(ms)))], 3),
        "max_ms": round(ms[-1], 3),
    }


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--requests", type=int, default=1000)
    ap.add_argument("--duration", type=float, default=300.0, help="sim seconds of the lock-step run")
    ap.add_argument("--no-view", action="store_true", help="serve without the 3D view")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as data:
        proc, url = start_cli_server(Path(data), *(["--no-view"] if args.no_view else []))
        try:
            with httpx.Client(base_url=url, timeout=30) as c:
                idle_id = c.post("/api/runs", json={"scenario": "hover", "duration_s": 0.1}).json()["id"]
                while c.get(f"/api/runs/{idle_id}").json()["status"] != "finished":
                    time.sleep(0.05)
                idle = sample(c, f"/api/runs/{idle_id}", args.requests)
                run = c.post(
                    "/api/runs", json={"scenario": "paper-fault", "mode": "lockstep", "duration_s": args.duration}
                ).json()
                while c.get(f"/api/runs/{run['id']}").json()["k"] < 10:
                    time.sleep(0.01)
                busy = sample(c, f"/api/runs/{run['id']}", args.requests, while_running=run["id"])
                final = c.get(f"/api/runs/{run['id']}").json()
                c.post(f"/api/runs/{run['id']}/stop")
        finally:
            end_process(proc, signal.SIGTERM)
    print(
        json.dumps(
            {
                "idle": summary(idle),
                "while_lockstep_run_flies": summary(busy),
                "run_k_at_end_of_sampling": final["k"],
                "run_status": final["status"],
            },
            indent=2,
        )
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
