"""`quadftc bench http`: its parts on a real `quadftc serve`, small (the numbers are the bench's
job; here: they exist, are consistent, and nothing failed)."""

from __future__ import annotations

import pytest

from quadftc.bench import http as bench
from quadftc.cli import bench as cli_bench

pytestmark = [pytest.mark.slow, pytest.mark.realtime]


def test_http_bench_parts_measure_a_real_service():
    assert cli_bench.BENCHES["http"] == bench.__name__
    with bench.service() as served:
        url = served.url
        lat = bench.latency(url, n=30, lockstep=1, realtime=1)
        cap = bench.capacity(url, seconds=1.0, largest=2, pid=served.pid, cpu_at=(1, 2))
        big = bench.load(url, seconds=2.0, realtime=1, clients=2, max_requests=300)
    for what in ("run", "telemetry"):
        assert lat["idle"][what]["n"] == lat["busy"][what]["n"] == 30
        assert 0 < lat["idle"][what]["median_ms"] <= lat["idle"][what]["p99_ms"]
        assert lat["median_ratio"][what] > 0
    assert lat["runs_still_flying"] == 2  # measured while both runs flew
    assert [s["runs"] for s in cap["ramp"]] == [1, 2]  # the counts of cpu_at are always flown
    assert cap["largest_without_missed_deadline"] in (0, 1, 2)
    for step in cap["ramp"]:
        assert step["all_flew"], step
        assert all(s >= 40 for s in step["steps"])  # paced steps flown over the 1 s window at least
        # the service's own misses are the misses less the stall-made ones, never more, never < 0
        assert all(0 <= own <= m for own, m in zip(step["own_missed"], step["missed"]))
        assert step["machine_stalls"]["priority"] in ("fifo", "normal")
        cpu = step["cpu"]
        assert cpu["runs_flying"] == step["runs"] and step["errors"] == []
        assert cpu["plant_processes"] >= step["runs"]  # one plant process per run, at least
        # the interpreter's threads are a part of the service process's CPU, all runs together; the
        # kernel counts both in 10 ms ticks, per thread and per process, read a moment apart, so over
        # a window of about a second they may differ by a few ticks (seen: 2)
        ticks = 100.0 * 0.01 * 4 / cpu["window_s"]  # four ticks, in percent of a core over the window
        # zero is a measure too: with real-time runs' loops in their own processes, the service's Python
        # threads may take less than one 10 ms tick in a 1 s window
        assert 0 <= cpu["service_interpreter_cpu_percent"] <= cpu["service_cpu_percent_per_run"] * step["runs"] + ticks
        assert cpu["service_cpu_percent_per_run"] > 0 and cpu["plants_cpu_percent_per_run"] > 0
        assert cpu["cpu_percent_per_run"] == pytest.approx(
            cpu["service_cpu_percent_per_run"] + cpu["plants_cpu_percent_per_run"], rel=1e-9
        )
    assert set(cap["realtime_cpu_percent"]) == {"1", "2"}
    for step in cap["ramp"]:  # a 1 s window: every flight shorter than the recent 10 s, all of it recent
        assert 0 < step["recent"]["seconds"] < 10.0
        assert step["recent"]["late_ms_p99_max"] == step["late_ms_p99_max"], step
        assert cap["late_ms_p99_max"][str(step["runs"])] == {
            "flight": step["late_ms_p99_max"],
            "recent": step["recent"]["late_ms_p99_max"],
        }
    assert big["requests"] > 0 and big["errors"] == 0 and big["runs_finished"] == 1
