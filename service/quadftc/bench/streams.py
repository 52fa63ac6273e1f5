"""Stream subscribers' cost: a lock-step run's step period and GET latency while live streams follow it.

    quadftc bench streams [--json FILE] [--quick]

The service is a real `quadftc serve` (quadftc.bench.http.service). One lock-step run flies per
phase; a phase opens its server-sent-event streams (GET /api/runs/{id}/sse, each read as fast as
it comes, every row) from threads of a child process, so that their reading does not hold up the
measuring client's interpreter, and then, for `window_s`, this process reads the run
(GET /api/runs/{id}) back to back. Each read gives a latency and the run's step k at that
moment: the step period is the wall time over the steps made, in slices of SLICE_S.

Phases, on the service as shipped (max_stream_subscribers 16): 0 streams (the baseline), 16, and
100 tried (those beyond the cap are answered 429 and hold nothing); then, on a service whose cap
is raised to 100, 0 and 100 streams: what the cap spares a run. Every figure is also a ratio
against the 0-stream baseline of the same service, measured minutes apart on the same machine.
"""

from __future__ import annotations

import multiprocessing as mp
import statistics
import threading
import time
from collections import Counter
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from multiprocessing.connection import Connection

from quadftc.bench.http import HOVER, service

SLICE_S = 0.1  # wall time one period sample spans (a read takes about a millisecond: a slice holds many)
CAP = 16  # the service's default max_stream_subscribers
TRIED = 100


@dataclass
class _Streams:
    """`n` SSE clients of one run, each in a thread reading its bytes until stop() (or the run ends)."""

    url: str
    run_id: str
    n: int
    statuses: list[int] = field(default_factory=list)
    bytes_read: int = 0
    _lock: threading.Lock = field(default_factory=threading.Lock)
    _stop: threading.Event = field(default_factory=threading.Event)
    _threads: list[threading.Thread] = field(default_factory=list)

    def open(self, timeout_s: float = 60.0) -> None:
        answered = threading.Semaphore(0)
        for _ in range(self.n):
            t = threading.Thread(target=self._follow, args=(answered,), daemon=True)
            t.start()
            self._threads.append(t)
        deadline = time.monotonic() + timeout_s
        for _ in range(self.n):  # every stream has its answer (200 and the first bytes, or a refusal)
            if not answered.acquire(timeout=max(0.0, deadline - time.monotonic())):
                raise TimeoutError(f"the service did not answer {self.n} stream requests within {timeout_s} s")

    def _follow(self, answered: threading.Semaphore) -> None:
        import httpx

        try:
            with (
                httpx.Client(base_url=self.url, timeout=60) as c,
                c.stream("GET", f"/api/runs/{self.run_id}/sse") as r,
            ):
                with self._lock:
                    self.statuses.append(r.status_code)
                first = True
                for chunk in r.iter_raw():
                    if first:
                        answered.release()
                        first = False
                    with self._lock:
                        self.bytes_read += len(chunk)
                    if self._stop.is_set():
                        break
                if first:
                    answered.release()
        except httpx.HTTPError:
            with self._lock:
                self.statuses.append(0)  # no answer at all
            answered.release()

    def close(self) -> None:
        self._stop.set()
        for t in self._threads:
            t.join(30)


def _follow_in_child(url: str, run_id: str, n: int, conn: Connection) -> None:
    """The child's side: open the streams, send their answers, read until told to stop, send the bytes read."""
    streams = _Streams(url, run_id, n)
    streams.open()
    conn.send(list(streams.statuses))
    conn.recv()
    streams.close()
    conn.send(streams.bytes_read)


@contextmanager
def _streams_process(url: str, run_id: str, n: int) -> Iterator[dict]:
    """`n` streams of the run held by a child process while the body runs; yields a dict that holds
    their answers ("statuses") and, once the body is done, the bytes they read ("bytes_read")."""
    ctx = mp.get_context("spawn")
    here, there = ctx.Pipe()
    child = ctx.Process(target=_follow_in_child, args=(url, run_id, n, there), daemon=True)
    child.start()
    out: dict = {}
    try:
        if not here.poll(120):
            raise TimeoutError(f"the stream process did not open {n} streams within 120 s")
        out["statuses"] = here.recv()
        yield out
        here.send("stop")
        out["bytes_read"] = here.recv() if here.poll(60) else 0
    finally:
        child.join(30)
        if child.is_alive():
            child.kill()
            child.join()


def _stats(samples: list[float]) -> dict:
    s = sorted(samples)
    return {"n": len(s), "median": statistics.median(s), "p99": s[min(len(s) - 1, int(0.99 * len(s)))]}


def _measure(c, run_id: str, window_s: float) -> dict:
    """GET latencies [ms] and step periods [ms] of the run over `window_s`."""
    latency, marks = [], []
    end = time.monotonic() + window_s
    while (now := time.monotonic()) < end:
        t0 = time.perf_counter()
        run = c.get(f"/api/runs/{run_id}").json()
        latency.append((time.perf_counter() - t0) * 1e3)
        marks.append((now, run["k"]))
    periods, (t_a, k_a) = [], marks[0]
    for t_b, k_b in marks[1:]:
        if t_b - t_a >= SLICE_S and k_b > k_a:
            periods.append((t_b - t_a) / (k_b - k_a) * 1e3)
            t_a, k_a = t_b, k_b
    return {"get_ms": _stats(latency), "period_ms": _stats(periods)}


def _phase(url: str, subscribers: int, window_s: float) -> dict:
    import httpx

    with httpx.Client(base_url=url, timeout=60) as c:
        spec = {**HOVER, "duration_s": 3600.0}
        run_id = c.post("/api/runs", json={"spec": spec, "mode": "lockstep"}).json()["id"]
        deadline = time.monotonic() + 60
        while c.get(f"/api/runs/{run_id}").json()["k"] < 1:  # flying before anyone follows it
            if time.monotonic() > deadline:
                raise RuntimeError("the lock-step run did not start within 60 s")
            time.sleep(0.05)
        try:
            with _streams_process(url, run_id, subscribers) as streams:
                time.sleep(0.5)  # the streams are reading before the window opens
                measured = _measure(c, run_id, window_s)
                status = c.get(f"/api/runs/{run_id}").json()["status"]
                c.post(f"/api/runs/{run_id}/stop")  # ends the streams too
        finally:
            c.post(f"/api/runs/{run_id}/stop")
    answers = Counter(streams["statuses"])
    return {
        "streams_tried": subscribers,
        "streams_open": answers.get(200, 0),
        "refused_429": answers.get(429, 0),
        "other_answers": {str(k): v for k, v in answers.items() if k not in (200, 429)},
        "stream_mib_read": streams.get("bytes_read", 0) / 2**20,
        "run_status_while_measured": status,
        **measured,
    }


def _with_ratios(phases: dict[str, dict]) -> dict[str, dict]:
    base = phases["0"]
    for phase in phases.values():
        for what in ("get_ms", "period_ms"):
            phase[what]["median_ratio"] = phase[what]["median"] / base[what]["median"]
            phase[what]["p99_ratio"] = phase[what]["p99"] / base[what]["p99"]
    return phases


def run(quick: bool = False) -> dict:
    window_s = 2.0 if quick else 8.0
    with service() as served:
        capped = {"0": _phase(served.url, 0, window_s), str(CAP): _phase(served.url, CAP, window_s)}
        capped[f"{TRIED}_tried"] = _phase(served.url, TRIED, window_s)
    with service(settings={"QUADFTC_MAX_STREAM_SUBSCRIBERS": str(TRIED)}) as served:
        uncapped = {"0": _phase(served.url, 0, window_s), str(TRIED): _phase(served.url, TRIED, window_s)}
    return {
        "what": "lock-step step period and GET /api/runs/{id} latency with live SSE streams on the run",
        "window_s": window_s,
        "cap_16": _with_ratios(capped),
        "cap_raised_to_100": _with_ratios(uncapped),
    }


def summary_lines(res: dict) -> list[str]:
    lines = [f"streams: {res['what']} ({res['window_s']} s per phase)"]
    for service_name in ("cap_16", "cap_raised_to_100"):
        for name, p in res[service_name].items():
            g, s = p["get_ms"], p["period_ms"]
            lines.append(
                f"  {service_name:<17} {name:>10}: {p['streams_open']:3d} open, {p['refused_429']:3d} refused; "
                f"period {s['median']:.3f}/{s['p99']:.3f} ms (x{s['median_ratio']:.2f}/x{s['p99_ratio']:.2f}), "
                f"GET {g['median']:.2f}/{g['p99']:.2f} ms (x{g['median_ratio']:.2f}/x{g['p99_ratio']:.2f}) "
                "median/p99"
            )
    return lines
