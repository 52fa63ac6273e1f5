"""`quadftc bench controller-fmu --quick` (the numbers are the bench's job; here: it runs the real
FMUs end to end, reports every key, and the numbers are consistent)."""

from __future__ import annotations

import pytest

from quadftc.bench import controller_fmu as bench
from quadftc.cli import bench as cli_bench


@pytest.mark.slow
def test_controller_fmu_bench_reports_both_controllers_and_libcosim(controller_fmu):
    assert cli_bench.BENCHES["controller-fmu"] == bench.__name__
    res = bench.run(quick=True)
    n = res["steps"]
    for who in ("controller_fmu", "python"):
        inner, outer = res[who]["inner_step_us"], res[who]["outer_step_us"]
        assert inner["n"] + outer["n"] == n and outer["n"] == n // 5  # every step timed, N = 5
        for s in (inner, outer):
            assert 0.0 < s["median"] <= s["p99"]
    via = res["controller_fmu_via_fmpy"]  # one flight of the same steps through fmpy's wrappers
    assert via["inner_step_us"]["n"] + via["outer_step_us"]["n"] == n  # quick: one repetition
    assert all(via[key]["median"] > 0.0 for key in via)
    lc = res["libcosim"]
    assert lc["realtime_factor"] == pytest.approx(lc["flight_s"] / lc["wall_s_median"])
    assert lc["plant_only_wall_s_median"] > 0.0
    assert set(res["meets_targets"]) == set(res["targets"])
    assert any("libcosim" in line for line in bench.summary_lines(res))
