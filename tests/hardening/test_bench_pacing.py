"""`quadftc bench pacing`: one small batch of each way on real plant processes (the numbers are
the bench's job; here: they exist, are consistent, and every flight finished)."""

from __future__ import annotations

import pytest

from quadftc.bench import pacing as bench
from quadftc.cli import bench as cli_bench

pytestmark = [pytest.mark.slow, pytest.mark.realtime]


@pytest.mark.parametrize("way", list(bench.WAYS))
def test_pacing_bench_flies_real_plants_and_reports_both_ways(way):
    assert cli_bench.BENCHES["pacing"] == bench.__name__
    res = bench.batch(1, bench.WAYS[way], seconds=2.0)
    assert res["steps"] == [100]  # every step of the 2 s flight, flown paced
    assert 0.0 <= res["late_ms_median"] <= res["late_ms_p99"] <= res["late_ms_max"]
    assert 0.0 < res["plant_cpu_percent_per_run"] < 100.0  # one plant: a share of one core
    assert res["controller_cpu_percent_per_run"] > 0.0
    assert res["machine_stalls"]["priority"] in ("fifo", "normal")
