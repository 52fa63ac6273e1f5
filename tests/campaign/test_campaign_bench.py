"""`quadftc bench campaign --quick` as a user runs it: the JSON keys the figures are read from,
measured on real local clusters of one and two workers, and a quiet terminal."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

pytestmark = pytest.mark.slow


def test_the_campaign_bench_reports_both_clusters_and_prints_no_dask_log(tmp_path):
    out = tmp_path / "bench.json"
    cmd = [sys.executable, "-m", "quadftc.cli", "bench", "campaign", "--quick", "--json", str(out)]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    res = json.loads(out.read_text())  # one bench: its own keys (`quadftc bench` nests them under "campaign")
    assert res["flights_per_s_1"] > 0 and res["flights_per_s_2"] > 0
    assert res["scaling"] == pytest.approx(res["flights_per_s_2"] / res["flights_per_s_1"], rel=1e-12)
    assert res["one_worker"]["workers"] == 1 and res["two_workers"]["workers"] == 2
    assert res["one_worker"]["flights"] == res["two_workers"]["flights"] > 0
    # Two local clusters are up at once; closed in the wrong order, the second one's shutdown
    # printed distributed's INFO lines (a local cluster quiets them only while it is up).
    terminal = done.stdout + done.stderr
    assert " - INFO - " not in terminal, terminal[-2000:]
