"""`quadftc bench http`: its parts on a real `quadftc serve`, small (the numbers are the bench's
job; here: they exist, are consistent, and nothing failed)."""

from __future__ import annotations

import pytest

from quadftc.bench import http as bench
from quadftc.cli import bench as cli_bench

pytestmark = [pytest.mark.slow, pytest.mark.realtime]


def test_http_bench_parts_measure_a_real_service():
    assert cli_bench.BENCHES["http"] == bench.__name__
    with bench.serving() as url:
        lat = bench.latency(url, n=30, lockstep=1, realtime=1)
        cap = bench.capacity(url, seconds=1.0, largest=2)
        big = bench.load(url, seconds=2.0, realtime=1, clients=2, max_requests=300)
    for what in ("run", "telemetry"):
        assert lat["idle"][what]["n"] == lat["busy"][what]["n"] == 30
        assert 0 < lat["idle"][what]["median_ms"] <= lat["idle"][what]["p99_ms"]
        assert lat["median_ratio"][what] > 0
    assert lat["runs_still_flying"] == 2  # measured while both runs flew
    assert [s["runs"] for s in cap["ramp"]][:1] == [1] and cap["largest_without_missed_deadline"] in (0, 1, 2)
    assert all(s["all_finished"] for s in cap["ramp"])
    assert big["requests"] > 0 and big["errors"] == 0 and big["runs_finished"] == 1
