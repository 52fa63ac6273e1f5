"""`quadftc reproduce --quick` as a user runs it (a real subprocess, 2 worker processes), and its
outputs checked against direct flights: the report's numbers must come from the runs."""

from __future__ import annotations

import json
import struct
import subprocess
import sys
import time

import pytest

from quadftc.engine.inprocess import fly
from quadftc.reproduce.envelope import Tolerance
from quadftc.reproduce.pipeline import FIGURES
from quadftc.reproduce.report import fmt_tolerated
from quadftc.sim.scenario import ScenarioSpec

pytestmark = [pytest.mark.slow, pytest.mark.timeout(600)]  # its fixture runs the whole quick reproduction

# Wall-clock timings differ between any two flights; every other metric is deterministic.
TIMING_KEYS = {"mpc_solve_ms_median", "mpc_solve_ms_p99"}
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def quick(tmp_path_factory, quadrotor_fmu):
    out = tmp_path_factory.mktemp("reproduce-quick")
    start = time.perf_counter()
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "quadftc.cli",
            "reproduce",
            "--quick",
            "--out",
            str(out),
            "--jobs",
            "2",
            "--transport",
            "inproc",
            "--fmu",
            str(quadrotor_fmu),
            "--no-progress",
        ],
        check=False,
        capture_output=True,
        text=True,
        timeout=240,  # generous: the target is < 60 s on 2 shared cores
    )
    wall = time.perf_counter() - start
    assert proc.returncode == 0, proc.stderr[-3000:]
    doc = json.loads((out / "metrics.json").read_text())
    return out, doc, (out / "report.md").read_text(), wall, proc.stderr


def test_every_figure_is_a_nonempty_png(quick):
    out = quick[0]
    for name in FIGURES.values():
        raw = (out / name).read_bytes()
        assert raw[:8] == PNG_SIGNATURE, name
        assert raw[12:16] == b"IHDR", name
        width, height = struct.unpack(">II", raw[16:24])
        assert width >= 300 and height >= 200, (name, width, height)  # a real plot, not a stub
        assert len(raw) > 10_000, name  # axes, lines and text: far more than an empty canvas


def test_report_shows_every_figure_and_names_the_transport(quick):
    _, doc, report, _, _ = quick
    for name in FIGURES.values():
        assert f"]({name})" in report, name
    assert doc["transport"]["name"] == "inproc"
    assert "**Transport:** `inproc`" in report
    assert doc["meta"]["quick"] is True and doc["meta"]["n_runs"] == len(doc["runs"])


@pytest.mark.parametrize("pick", ["paper-fault", "envelope-edge"])
def test_metrics_json_matches_a_direct_flight_of_the_same_spec(quick, quadrotor_fmu, pick):
    doc = quick[1]
    if pick == "envelope-edge":  # the largest tolerated loss of effectiveness at T-bar = 2 N
        sweep = doc["envelope"]["T=2/alone/loe"]
        hi = sweep["tolerated_interval"]["hi"]
        pick = next(p["run"] for p in sweep["points"] if p["magnitude"] == hi)
    stored = doc["runs"][pick]
    direct = fly(ScenarioSpec.model_validate(stored["spec"]), fmu_path=quadrotor_fmu)
    assert direct.status.value == stored["status"] == "finished"
    expect = json.loads(json.dumps(direct.metrics))  # the same JSON round trip as metrics.json
    for key, value in expect.items():
        if key not in TIMING_KEYS:
            assert stored["metrics"][key] == value, (pick, key)  # deterministic: bit for bit


def test_envelope_table_and_verdicts_come_from_the_stored_runs(quick):
    _, doc, report, _, _ = quick
    tol = Tolerance(**{k: doc["tolerance"][k] for k in ("peak_m", "last5_m", "fallback_frac")})
    for key, sweep in doc["envelope"].items():
        for p in sweep["points"]:
            run = doc["runs"][p["run"]]
            assert p["peak_m"] == run["metrics"]["max_err_post_fault_m"]
            assert p["tolerated"] == tol.judge(run["status"], run["metrics"])[0], p["run"]
        # the table cell is the interval recomputed from the stored points
        from quadftc.reproduce.envelope import Point, Sweep

        s = Sweep(sweep["axis"], sweep["combined_with_paper_fault"], sweep["T_bar_N"], tuple(sweep["grid"]))
        s.points = {p["magnitude"]: Point(**p) for p in sweep["points"]}
        assert s.interval() == sweep["tolerated_interval"]
        assert fmt_tolerated(s) in report, key


def test_hover_bound_of_paper_notes_is_stated(quick):
    _, doc, report, _, _ = quick
    assert round(100 * doc["hover_loe_bound_T2"], 1) == 7.2  # docs/paper-notes.md: L <= 7.2 % for T-bar = 2 N
    assert "L = 7.2 %" in report
    assert "cannot hold with T̄ = 2 N" in report


def test_stability_numbers_in_the_report(quick):
    _, doc, report, _, _ = quick
    st = doc["stability"]
    assert st["c1"] and st["c2"]
    assert f"LHS {st['c2_lhs']:.4f} ≤ RHS {st['c2_rhs']:.4f}" in report


def test_quick_is_quick(quick):
    # --quick is meant to take under a minute on two cores; allow for cores shared with other suites.
    assert quick[3] < 120, f"quick reproduce took {quick[3]:.0f} s"


def test_the_recovery_sections_come_from_the_stored_runs(quick):
    _, doc, report, _, _ = quick
    rec = doc["recovery"]
    for heading in (
        "## Controllers side by side: paper, tuned, no adaptation, PID",
        '## The tuned profile (`controller.profile: "tuned"`)',
        "## Why the estimates do not approach the true values: identifiability",
        "## What sets the recovery time: sensitivity of the paper fault",
        "## Anti-windup: holding the estimates while the inputs saturate",
    ):
        assert heading in report, heading
    for study, row in rec["comparison"]["studies"].items():
        assert set(row) == {"paper", "tuned", "no-adaptation", "pid"}, study
        for cell in row.values():  # each cell is its run's metrics, as stored
            assert cell["rmse_m"] == doc["runs"][cell["run"]]["metrics"]["rmse_m"]
    fault = rec["comparison"]["studies"]["paper-fault"]
    assert fault["tuned"]["max_err_post_fault_m"] <= 0.03 < fault["paper"]["max_err_post_fault_m"]
    assert all(t["met"] for t in rec["tuned"]["targets"] if t["study"] in rec["comparison"]["studies"])
    assert rec["tuned"]["stability"]["c1"] and rec["tuned"]["stability"]["c2"]
    assert rec["sensitivity_quick"] and "*Quick version: only" in report  # the whole study is too slow for it
    for row in rec["sensitivity"]:  # each row is its run's metrics, as stored
        assert row["max_err_post_fault_m"] == doc["runs"][row["run"]]["metrics"]["max_err_post_fault_m"]
    ex = rec["identifiability"]["paper"]["excitation"]
    assert ex["translation_gram_ratio"] < 1e-3  # the thrust gain and vertical bias are not told apart
