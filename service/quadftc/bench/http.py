"""HTTP benchmark: API latency while runs fly, how many real-time runs one service holds
without a missed deadline, and a bounded load test.

    quadftc bench http [--json FILE] [--quick]

The service is a real `quadftc serve` (a child process on a free loopback port, fresh data
directory, no view); the client is this process. Every latency is also given as a ratio against
the idle baseline measured in the same run (the machine's load moves both alike).

- latency: GET /api/runs/{id} and a telemetry page (100 rows), idle, then while `lockstep` lock-step
  runs and `realtime` real-time runs fly; median and p99 [ms].
- capacity: 1, 2, 4, 8, 16, 20, 24, 32 real-time runs at speed 1, all at once, each count flown
  `seconds` once all of them fly, then stopped. Each run's pacing (RunPublic.pacing: a step misses
  its deadline when its row comes after the next step was due) says whether it kept the wall
  clock; a sleep loop in a process of its own at FIFO priority (quadftc.bench.stalls) measures the
  machine's own stalls beside them, and the steps those make late are excused: what is left is the
  service's own misses. `largest_without_missed_deadline` is the largest count with none of its
  own, every smaller count clean too. `realtime_cpu_percent` {"1": ..., "20": ...}: the CPU of one
  real-time run, the service process and the plant processes together, in percent of one core,
  over the window in which all runs flew (at 1 and at 20 concurrent runs). `late_ms_p99_max`
  {"20": {"flight": ..., "recent": ...}, ...}: the worst run's late p99 over its whole flight (the
  other runs' starts included) and over its last 10 s (RunPublic.pacing.recent: the window alone).
- load: real-time runs fly while client threads send reads and fault injections as fast as they
  are answered, for a bounded time and number of requests: requests/s, errors, latency, deadlines.
"""

from __future__ import annotations

import functools
import os
import random
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from quadftc.api.schemas import PACING_RECENT_S
from quadftc.bench.stalls import StallMonitor, excused_steps, within
from quadftc.sim.core import LIVE_STATUSES, RunStatus

if TYPE_CHECKING:  # imported where used: the module loads without httpx
    import httpx

HOVER = {
    "name": "bench-hover",
    "reference": {"kind": "hover", "center": [0.0, 0.0, 1.0]},
    "initial": {"p": [0.0, 0.0, 1.0], "v": [0.0, 0.0, 0.0]},
}


def _spec(duration_s: float) -> dict:
    return {**HOVER, "duration_s": duration_s}


@dataclass(frozen=True)
class Served:
    """A running `quadftc serve`: its base URL and its process id (its plant processes are its children)."""

    url: str
    pid: int


@contextmanager
def service(max_live_runs: int = 64, settings: dict[str, str] | None = None) -> Iterator[Served]:
    """`quadftc serve` in a child process, fresh data directory, no view; `settings`: QUADFTC_*
    variables of its environment beyond the defaults."""
    with tempfile.TemporaryDirectory(prefix="quadftc-bench-http-") as data:
        env = {k: v for k, v in os.environ.items() if not k.startswith("QUADFTC_") or k == "QUADFTC_CACHE"}
        env.update(QUADFTC_CONFIG=str(Path(data) / "none.toml"), QUADFTC_MAX_LIVE_RUNS=str(max_live_runs))
        env.update(settings or {})
        cmd = [sys.executable, "-m", "quadftc.cli", "serve", "--port", "0", "--no-view", "--data", data]
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
        stdout = proc.stdout
        url = None
        try:
            if stdout is None:  # stdout=PIPE always opens one
                raise RuntimeError("quadftc serve has no output pipe")
            for line in stdout:
                if line.startswith("quadftc: serving on "):
                    url = line.split()[-1]
                    break
            if url is None:
                raise RuntimeError("quadftc serve ended without reporting its address")
            threading.Thread(target=stdout.read, daemon=True).start()  # keep the pipe from filling
            yield Served(url, proc.pid)
        finally:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(60)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


@contextmanager
def serving(max_live_runs: int = 64) -> Iterator[str]:
    """`quadftc serve` in a child process; yields its base URL."""
    with service(max_live_runs) as served:
        yield served.url


def _ms(samples: list[float]) -> dict:
    s = sorted(samples)
    if not s:
        return {"n": 0, "median_ms": None, "p99_ms": None, "max_ms": None}
    return {
        "n": len(s),
        "median_ms": statistics.median(s),
        "p99_ms": s[min(len(s) - 1, int(0.99 * len(s)))],
        "max_ms": s[-1],
    }


def _timed(c, path: str, n: int, **params) -> list[float]:
    out = []
    for _ in range(n):
        t0 = time.perf_counter()
        r = c.get(path, params=params or None)
        out.append((time.perf_counter() - t0) * 1e3)
        r.raise_for_status()
    return out


def _wait(c, run_id: str, done, timeout: float = 120.0) -> dict:
    deadline = time.monotonic() + timeout
    while True:
        run = c.get(f"/api/runs/{run_id}").json()
        if done(run) or time.monotonic() > deadline:
            return run
        time.sleep(0.05)


def _ended(run: dict) -> bool:
    return run["status"] not in LIVE_STATUSES


def _start(c, n: int, duration_s: float, mode: str) -> list[str]:
    ids = [c.post("/api/runs", json={"spec": _spec(duration_s), "mode": mode}).json()["id"] for _ in range(n)]
    for run_id in ids:
        _wait(c, run_id, lambda r: r["k"] > 0 or _ended(r), 60)
    return ids


def _reads(c, run_id: str, n: int) -> dict:
    """Latencies of `n` reads of the run and of `n` telemetry pages (100 rows)."""
    return {
        "run": _ms(_timed(c, f"/api/runs/{run_id}", n)),
        "telemetry": _ms(_timed(c, f"/api/runs/{run_id}/telemetry", n, start=0, limit=100)),
    }


def latency(url: str, n: int, lockstep: int, realtime: int) -> dict:
    import httpx

    with httpx.Client(base_url=url, timeout=60) as c:
        idle_id = c.post("/api/runs", json={"spec": _spec(2.0)}).json()["id"]
        _wait(c, idle_id, _ended)
        idle = _reads(c, idle_id, n)
        flying = _start(c, lockstep, 3600.0, "lockstep") + _start(c, realtime, 3600.0, "realtime")
        target = flying[-1]
        busy = _reads(c, target, n)
        live = [c.get(f"/api/runs/{r}").json()["status"] for r in flying]
        for run_id in flying:
            c.post(f"/api/runs/{run_id}/stop")
        for run_id in flying:  # ended before what comes next is measured
            _wait(c, run_id, _ended)
    ratio = {what: busy[what]["median_ms"] / idle[what]["median_ms"] for what in idle}
    ratio_p99 = {what: busy[what]["p99_ms"] / idle[what]["p99_ms"] for what in idle}
    return {
        "requests_each": n,
        "lockstep_runs": lockstep,
        "realtime_runs": realtime,
        "idle": idle,
        "busy": busy,
        "median_ratio": ratio,
        "p99_ratio": ratio_p99,
        "runs_still_flying": live.count(RunStatus.running),
    }


RAMP = (1, 2, 4, 8, 16, 20, 24, 32)  # concurrent real-time runs tried; 20 is what one service should hold
CPU_AT = (1, 20)  # the counts realtime_cpu_percent is given at
FLIGHT_CAP_S = 600.0  # a ramp run's duration: it is stopped once measured, this only bounds a runaway


def _cpu_seconds(procs: dict) -> dict[int, float]:
    """CPU seconds (user + system) so far of each psutil.Process; a process that ended is left out."""
    import psutil  # type: ignore[import-untyped]  # no stubs; read for CPU times only

    out = {}
    for pid, proc in procs.items():
        try:
            t = proc.cpu_times()
        except psutil.Error:
            continue
        out[pid] = t.user + t.system
    return out


def _interpreter_cpu_s(proc) -> float:
    """CPU seconds so far of a process's interpreter threads: those that carry its own name (the
    threads Python starts inherit it; Zenoh's runtime threads name themselves rx-0, net-0, ...).
    Near 100 % of a core, they are what a service of one interpreter can no longer outgrow."""
    import psutil

    try:
        own = proc.name()[:15]  # the kernel's thread names are 15 characters at most
        total = 0.0
        for t in proc.threads():
            try:
                with open(f"/proc/{proc.pid}/task/{t.id}/comm", encoding="utf-8") as fh:
                    name = fh.read().strip()
            except OSError:  # the thread ended, or not Linux
                continue
            if name == own:
                total += t.user_time + t.system_time
        return total
    except psutil.Error:
        return 0.0


class _CpuWindow:
    """CPU of the service process and of its children (the plant processes) over a window, and the
    whole machine's busy share (every process, ours and others')."""

    def __init__(self, pid: int):
        import psutil

        service = psutil.Process(pid)
        self._service = pid
        self._procs = {pid: service, **{c.pid: c for c in service.children(recursive=True)}}
        psutil.cpu_percent(None)  # starts the machine-wide count
        self._t0 = time.perf_counter()
        self._cpu0 = _cpu_seconds(self._procs)
        self._interp0 = _interpreter_cpu_s(service)

    def close(self, runs: int) -> dict:
        """The figures, per run of the `runs` that flew through the whole window."""
        import psutil

        wall = time.perf_counter() - self._t0
        cpu1 = _cpu_seconds(self._procs)
        interp = _interpreter_cpu_s(self._procs[self._service]) - self._interp0
        spent = {pid: cpu1[pid] - self._cpu0[pid] for pid in cpu1 if pid in self._cpu0}
        service = spent.get(self._service, 0.0)
        plants = sum(v for pid, v in spent.items() if pid != self._service)
        per_run = 100.0 / wall / max(runs, 1)
        return {
            "window_s": wall,
            "runs_flying": runs,
            "plant_processes": len(self._procs) - 1,
            "service_cpu_percent_per_run": service * per_run,
            "plants_cpu_percent_per_run": plants * per_run,
            "cpu_percent_per_run": (service + plants) * per_run,
            "service_interpreter_cpu_percent": 100.0 * interp / wall,  # all runs together, of one core
            "machine_cpu_percent": psutil.cpu_percent(None),  # of all cores, the window's
        }


def _flying(c, ids: list[str]) -> set[str]:
    return {r for r in ids if c.get(f"/api/runs/{r}").json()["status"] == RunStatus.running}


def _ramp_step(c, n: int, seconds: float, pid: int | None) -> dict:
    """`n` real-time runs at once: started, flown `seconds` more once all fly, stopped; their
    pacing, the machine's stalls beside them, and the CPU they took (per run that flew through
    the whole window: one whose plant never came up takes none)."""
    monitor = StallMonitor()  # from before the first run is asked for to after the last ended
    t_start = time.time()
    try:
        ids = _start(c, n, FLIGHT_CAP_S, "realtime")
        before = _flying(c, ids)
        cpu = _CpuWindow(pid) if pid is not None else None
        time.sleep(seconds)
        through = before & _flying(c, ids)
        used = cpu.close(len(through)) if cpu is not None else None
        for run_id in ids:
            c.post(f"/api/runs/{run_id}/stop")
        runs = [_wait(c, run_id, _ended, 120) for run_id in ids]
        stalls = monitor.stop()
    finally:
        monitor.close()
    gaps = within(stalls, t_start, time.time())
    excused = excused_steps(gaps)
    pacing = [r.get("pacing") or {} for r in runs]
    missed = [p.get("missed") for p in pacing]
    own = [None if m is None else max(0, m - excused) for m in missed]
    flew = len(through) == n and all(r["status"] == RunStatus.stopped and not r["error"] for r in runs)
    return {
        "runs": n,
        "all_flew": flew,  # every run flew paced through the window until it was stopped, none failed
        "errors": sorted({r["error"] for r in runs if r["error"]}),
        "missed": missed,
        "excused_by_stalls": excused,
        "own_missed": own,
        "first_missed": [p.get("first_missed") for p in pacing],
        "steps": [p.get("steps") for p in pacing],
        "late_ms_median": statistics.median(p.get("late_ms_median") or 0.0 for p in pacing),
        "late_ms_p99_max": max((p.get("late_ms_p99") or 0.0) for p in pacing),
        "late_ms_max": max((p.get("late_ms_max") or 0.0) for p in pacing),
        # the last PACING_RECENT_S of each flight: all n fly then when `seconds` is at least that
        "recent": {
            "seconds": min(((p.get("recent") or {}).get("seconds") or 0.0) for p in pacing),
            "missed": [(p.get("recent") or {}).get("missed") for p in pacing],
            "late_ms_median": statistics.median(((p.get("recent") or {}).get("late_ms_median") or 0.0) for p in pacing),
            "late_ms_p99_max": max(((p.get("recent") or {}).get("late_ms_p99") or 0.0) for p in pacing),
        },
        "machine_stalls": {"priority": stalls["priority"], "gaps_ms": gaps},
        "cpu": used,
    }


def capacity(url: str, seconds: float, largest: int, pid: int | None = None, cpu_at: tuple[int, ...] = CPU_AT) -> dict:
    """The ramp: RAMP's counts up to `largest`, each flown at once for `seconds` after all fly. A
    step is clean when every run flew and none missed a deadline of its own: its misses, less the
    steps the machine's stalls beside it excuse (quadftc.bench.stalls.excused_steps). The ramp
    goes on through the counts of `cpu_at` whatever happens (they are measured anyway), beyond them
    only while clean. With the service's `pid`, each step has its CPU (service and plant processes)."""
    import httpx

    steps: list[dict] = []
    best, clean_so_far = 0, True
    with httpx.Client(base_url=url, timeout=60) as c:
        for n in (k for k in RAMP if k <= largest):
            if not clean_so_far and n > max(cpu_at):
                break
            step = _ramp_step(c, n, seconds, pid)
            steps.append(step)
            clean = step["all_flew"] and all(m == 0 for m in step["own_missed"])
            clean_so_far = clean_so_far and clean
            if clean_so_far:
                best = n
    cpu = {str(s["runs"]): s["cpu"]["cpu_percent_per_run"] for s in steps if s["cpu"] and s["runs"] in cpu_at}
    late = {str(s["runs"]): {"flight": s["late_ms_p99_max"], "recent": s["recent"]["late_ms_p99_max"]} for s in steps}
    return {
        "seconds_each": seconds,
        "largest_without_missed_deadline": best,
        "realtime_cpu_percent": cpu,
        "late_ms_p99_max": late,
        "ramp": steps,
        "note": "misses are the service's own: a run's missed deadlines less the steps the machine's own "
        "stalls (a FIFO-priority sleep loop beside the runs) excuse; cpu: percent of one core per run, the "
        "service process and the plant processes together, over the window in which all runs flew; "
        "late_ms_p99_max: the worst run's late p99 over its whole flight (the others' starts included) and "
        f"over its last {PACING_RECENT_S:g} s (all runs flying when seconds_each is at least that)",
    }


class _Tally:
    """Latencies and wrong answers, gathered from every client thread."""

    def __init__(self) -> None:
        self.latency_ms: list[float] = []
        self.errors: list[str] = []
        self._lock = threading.Lock()

    def add(self, ms: float, status: int | str, ok: tuple[int, ...]) -> None:
        with self._lock:
            self.latency_ms.append(ms)
            if status not in ok:
                self.errors.append(str(status))


def _request(c: httpx.Client, rng: random.Random, run_id: str, roll: float) -> tuple[httpx.Response, tuple[int, ...]]:
    """One read or fault injection, picked by `roll`; returns the response and the status codes
    that answer it rightly."""
    if roll < 0.4:
        return c.get(f"/api/runs/{run_id}"), (200,)
    if roll < 0.8:
        return c.get(f"/api/runs/{run_id}/telemetry", params={"start": rng.randrange(400), "limit": 100}), (200,)
    if roll < 0.9:
        return c.get(f"/api/runs/{run_id}/events"), (200,)
    fault = {"kind": "rotor_loe", "rotor": rng.randint(1, 4), "effectiveness": rng.uniform(0.97, 1.0)}
    return c.post(f"/api/runs/{run_id}/faults", json=fault), (201, 409)


def _load_client(url: str, ids: list[str], until: float, budget: int, tally: _Tally, seed: int) -> int:
    """Send requests as fast as they are answered until `until` or `budget`; returns how many were sent."""
    import httpx

    rng, sent = random.Random(seed), 0
    with httpx.Client(base_url=url, timeout=30) as c:
        while time.monotonic() < until and sent < budget:
            run_id, roll = rng.choice(ids), rng.random()
            t0 = time.perf_counter()
            ok: tuple[int, ...]
            status: int | str
            try:
                r, ok = _request(c, rng, run_id, roll)
                status = r.status_code
            except httpx.HTTPError as exc:
                status, ok = f"{type(exc).__name__}", ()
            tally.add((time.perf_counter() - t0) * 1e3, status, ok)
            sent += 1
    return sent


def load(url: str, seconds: float, realtime: int, clients: int, max_requests: int) -> dict:
    """The bigger version of tests/hardening/test_load.py: unthrottled clients."""
    import httpx

    with httpx.Client(base_url=url, timeout=60) as c:
        ids = _start(c, realtime, seconds + 4.0, "realtime")
    until = time.monotonic() + seconds
    tally = _Tally()
    client = functools.partial(_load_client, url, ids, until, max_requests // clients, tally)
    t0 = time.monotonic()
    with ThreadPoolExecutor(clients) as pool:
        sent = sum(pool.map(client, range(clients)))
    wall = time.monotonic() - t0
    with httpx.Client(base_url=url, timeout=60) as c:
        runs = [_wait(c, run_id, _ended, seconds + 120) for run_id in ids]
    pacing = [r.get("pacing") or {} for r in runs]
    return {
        "seconds": seconds,
        "realtime_runs": realtime,
        "clients": clients,
        "requests": sent,
        "requests_per_s": sent / wall,
        "errors": len(tally.errors),
        "error_kinds": sorted(set(tally.errors)),
        "latency": _ms(tally.latency_ms),
        "runs_finished": sum(r["status"] == RunStatus.finished for r in runs),
        "missed_deadlines": [p.get("missed") for p in pacing],
        "late_ms_p99": [p.get("late_ms_p99") for p in pacing],
    }


def run(quick: bool = False) -> dict:
    load_avg = os.getloadavg()
    with service() as served:
        url = served.url
        lat = latency(url, n=200 if quick else 1000, lockstep=1 if quick else 2, realtime=1 if quick else 2)
        cap = capacity(
            url,
            seconds=3.0 if quick else PACING_RECENT_S,  # the runs' recent pacing: just the window
            largest=2 if quick else 32,
            pid=served.pid,
            cpu_at=(1, 2) if quick else CPU_AT,
        )
        big = load(
            url,
            seconds=5.0 if quick else 20.0,
            realtime=2 if quick else 4,
            clients=4 if quick else 8,
            max_requests=2000 if quick else 20000,
        )
    return {
        "what": "HTTP latency while runs fly (ratio to idle), real-time runs held without a missed deadline "
        "of the service's own, CPU per real-time run, load",
        "get_run_busy_median_ms": lat["busy"]["run"]["median_ms"],
        "get_run_busy_p99_ms": lat["busy"]["run"]["p99_ms"],
        "get_run_median_ratio": lat["median_ratio"]["run"],
        "telemetry_busy_median_ms": lat["busy"]["telemetry"]["median_ms"],
        "telemetry_busy_p99_ms": lat["busy"]["telemetry"]["p99_ms"],
        "telemetry_median_ratio": lat["median_ratio"]["telemetry"],
        "realtime_runs_without_missed_deadline": cap["largest_without_missed_deadline"],
        "realtime_cpu_percent": cap["realtime_cpu_percent"],
        "load_requests_per_s": big["requests_per_s"],
        "load_errors": big["errors"],
        "latency": lat,
        "capacity": cap,
        "load": big,
        "load_average_at_start": list(load_avg),
        "load_average_at_end": list(os.getloadavg()),
    }


if __name__ == "__main__":
    import json

    print(json.dumps(run(quick="--quick" in sys.argv), indent=2))
