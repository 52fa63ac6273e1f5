"""Real-time pacing benchmark: how a paced plant waits for the due time of its next step.

    quadftc bench pacing [--json FILE] [--quick]

The same real-time flights (the paper's spiral at speed 1; each plant node in a process of its
own, the loops in this process, over Zenoh) with two ways of waiting, alternated in one run so the
machine's load moves both alike:

- spin (the baseline, what the plant did before): a timed wait to 2 ms before the due time, then
  a busy loop on the clock;
- sleep (what it does now): a timed wait to 1 ms before, then one absolute timed sleep.

At 1 and at `runs` concurrent flights, per way: the plant's publish lateness (publish time minus
due time over every step of every run: median, p99, max [ms]); the steps a plant flew on a held
command because the controller's came late (missed); CPU per run [% of one core] of the plant
processes and of this process (the controller side), over a window in which every run flies; the
machine's own stalls beside the flights (quadftc.bench.stalls, a FIFO-priority sleep loop). The
ratios are sleep over spin, from the same run.
"""

from __future__ import annotations

import multiprocessing as mp
import statistics
import threading
import time
from dataclasses import dataclass, field
from multiprocessing.context import SpawnProcess
from typing import TYPE_CHECKING

from quadftc.bench.stalls import StallMonitor
from quadftc.sim.core import RunStatus
from quadftc.sim.presets import preset

if TYPE_CHECKING:
    from quadftc.engine.zenoh import ZenohRun
    from quadftc.sim.scenario import ScenarioSpec

SPIN_S = 0.002  # the busy wait of the baseline: the last 2 ms of every 20 ms step
WAYS = {"spin": SPIN_S, "sleep": 0.0}
TAIL_STEPS = 10  # the CPU window closes this many steps before the first run ends (its plant still lives)


def _plant(endpoint: str, name: str, spin_s: float) -> SpawnProcess:
    """A plant node serving one run on `endpoint`, in a fresh interpreter (as the service spawns them)."""
    from quadftc.bus.plant_node import serve_plant
    from quadftc.bus.session import BusConfig
    from quadftc.plant.fmu_factory import FmuFactory

    child = mp.get_context("spawn").Process(
        target=serve_plant,
        args=(BusConfig(listen=(endpoint,)), name, FmuFactory(), 1),
        kwargs={"timeout": 600.0, "spin_s": spin_s},
        daemon=True,
    )
    child.start()
    return child


@dataclass
class _Batch:
    """Runs flying at once: the window in which all of them fly, for the CPU figures."""

    runs: int
    flying: int = 0
    all_flying: threading.Event = field(default_factory=threading.Event)
    one_ending: threading.Event = field(default_factory=threading.Event)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def started(self) -> None:
        with self.lock:
            self.flying += 1
            if self.flying == self.runs:
                self.all_flying.set()


def _fly(spec: ScenarioSpec, endpoint: str, name: str, batch: _Batch, out: list[ZenohRun]) -> None:
    from quadftc.engine.zenoh import ZenohOptions, ZenohRun

    options = ZenohOptions(connect=(endpoint,), plant=name, realtime=True, speed=1.0, start_timeout_s=120.0)
    run = ZenohRun(spec, options=options)
    first = True
    try:
        while (row := run.step()) is not None:
            if first:
                batch.started()
                first = False
            if int(row[0]) == run.n_steps - TAIL_STEPS:
                batch.one_ending.set()
    finally:
        run.close()
        batch.one_ending.set()  # a run that failed early ends the window too
    out.append(run)


def _cpu_s(procs) -> float:
    total = 0.0
    for p in procs:
        t = p.cpu_times()
        total += t.user + t.system
    return total


def _plant_figures(runs: list[ZenohRun]) -> dict:
    """The plants' own account of the flights (their final status)."""
    from quadftc.bus.ctrl_node import RunOutcome

    outcomes = [r.outcome for r in runs]
    stats = [dict(o.plant_status.stats) for o in outcomes if isinstance(o, RunOutcome) and o.plant_status]
    stats = [s for s in stats if dict(s.get("jitter", {})).get("n", 0) > 0]
    if not stats:
        raise RuntimeError("no paced plant reported its publish times")
    jitter = [dict(s["jitter"]) for s in stats]
    return {
        "late_ms_median": statistics.median(j["median_us"] for j in jitter) / 1e3,
        "late_ms_p99": max(j["p99_us"] for j in jitter) / 1e3,  # the worst run's
        "late_ms_max": max(j["max_us"] for j in jitter) / 1e3,
        "missed": [int(s.get("held_steps", -1)) for s in stats],
        "steps": [int(s.get("steps", 0)) for s in stats],
    }


def batch(n: int, spin_s: float, seconds: float) -> dict:
    """`n` real-time flights at once, their plants waiting the `spin_s` way."""
    import psutil  # type: ignore[import-untyped]  # no stubs; read for CPU times only

    from quadftc.bus.session import loopback_endpoint

    spec = preset("paper-nominal").with_overrides(duration_s=seconds)
    endpoints = [loopback_endpoint() for _ in range(n)]
    names = [f"bench-pacing-{i}" for i in range(n)]
    children = [_plant(ep, name, spin_s) for ep, name in zip(endpoints, names)]
    monitor = StallMonitor()
    b = _Batch(n)
    finished: list[ZenohRun] = []
    threads = [
        threading.Thread(target=_fly, args=(spec, ep, name, b, finished), daemon=True)
        for ep, name in zip(endpoints, names)
    ]
    try:
        for t in threads:
            t.start()
        if not b.all_flying.wait(120.0):
            raise RuntimeError(f"only {b.flying} of {n} flights started")
        plants, me = [psutil.Process(c.pid) for c in children], psutil.Process()
        t0, plant0, me0 = time.perf_counter(), _cpu_s(plants), _cpu_s([me])
        b.one_ending.wait(seconds + 120.0)
        window = time.perf_counter() - t0
        plant_cpu, my_cpu = _cpu_s(plants) - plant0, _cpu_s([me]) - me0
        for t in threads:
            t.join(seconds + 120.0)
        stalls = monitor.stop()
    finally:
        monitor.close()
        for c in children:
            c.join(10.0)
            if c.is_alive():
                c.kill()
    if len(finished) != n:
        raise RuntimeError(f"{n - len(finished)} of {n} flights did not end")
    # A flight may fail on a machine loaded far beyond its cores (the controller falls so far
    # behind that its plant has ended): it is counted, and its plant's figures still count.
    failed = [r.error or r.status.value for r in finished if r.status is not RunStatus.finished]
    return {
        "runs": n,
        "failed": failed,
        **_plant_figures(finished),
        "cpu_window_s": window,
        "plant_cpu_percent_per_run": 100.0 * plant_cpu / window / n,
        "controller_cpu_percent_per_run": 100.0 * my_cpu / window / n,
        "machine_stalls": {k: stalls[k] for k in ("priority", "stalls", "stall_max_ms", "stalls_over_20ms")},
    }


def compare(n: int, seconds: float, rounds: int) -> dict:
    """Both ways at `n` concurrent flights, alternated `rounds` times (spin, sleep, spin, ...);
    the figures of each way are the medians over its rounds."""
    per_way: dict[str, list[dict]] = {way: [] for way in WAYS}
    for _ in range(rounds):
        for way, spin_s in WAYS.items():
            per_way[way].append(batch(n, spin_s, seconds))
    out: dict[str, object] = {"runs": n, "rounds": rounds}
    keys = (
        "late_ms_median",
        "late_ms_p99",
        "late_ms_max",
        "plant_cpu_percent_per_run",
        "controller_cpu_percent_per_run",
    )
    for way, results in per_way.items():
        out[way] = {k: statistics.median(r[k] for r in results) for k in keys} | {"each": results}
    spin, sleep = out["spin"], out["sleep"]
    assert isinstance(spin, dict) and isinstance(sleep, dict)
    out["sleep_over_spin"] = {k: sleep[k] / spin[k] if spin[k] else None for k in keys}
    return out


def _warm() -> None:
    """The compiled MPC and the built FMU, before anything is timed."""
    from quadftc.engine.inprocess import fly

    fly(preset("paper-nominal").with_overrides(duration_s=0.5))


def run(quick: bool = False) -> dict:
    _warm()
    seconds, rounds = (4.0, 1) if quick else (10.0, 2)
    counts = (1, 2) if quick else (1, 4)
    results = {f"runs_{n}": compare(n, seconds, rounds) for n in counts}
    top = results[f"runs_{counts[-1]}"]
    return {
        "what": "a real-time plant's wait for its step: busy loop (spin, before) vs timed sleep (now), same run",
        "seconds_each": seconds,
        "late_ms_p99_sleep": top["sleep"]["late_ms_p99"],
        "late_ms_p99_spin": top["spin"]["late_ms_p99"],
        "plant_cpu_percent_per_run_sleep": top["sleep"]["plant_cpu_percent_per_run"],
        "plant_cpu_percent_per_run_spin": top["spin"]["plant_cpu_percent_per_run"],
        **results,
    }


def summary_lines(res: dict) -> list[str]:
    lines = [f"pacing: {res['what']} ({res['seconds_each']:.0f} s flights)"]
    for key, val in res.items():
        if not key.startswith("runs_"):
            continue
        lines.append(f"  {val['runs']} concurrent run(s), medians over {val['rounds']} round(s):")
        for way in WAYS:
            w = val[way]
            lines.append(
                f"    {way:5s}: late median {w['late_ms_median']:.3f} ms, p99 {w['late_ms_p99']:.3f} ms, "
                f"max {w['late_ms_max']:.2f} ms; CPU per run: plant {w['plant_cpu_percent_per_run']:.2f} %, "
                f"controller {w['controller_cpu_percent_per_run']:.2f} %"
            )
        r = val["sleep_over_spin"]
        lines.append(
            f"    sleep/spin: plant CPU {r['plant_cpu_percent_per_run']:.2f}x, late p99 {r['late_ms_p99']:.2f}x"
        )
    return lines


if __name__ == "__main__":
    import json
    import sys

    print(json.dumps(run(quick="--quick" in sys.argv), indent=2))
