"""`quadftc run` as a user runs it: a real subprocess, real files."""

from __future__ import annotations

import csv
import json
import subprocess
import sys


def test_run_writes_metrics_json_and_telemetry_csv(tmp_path, quadrotor_fmu):
    out, tel = tmp_path / "m.json", tmp_path / "t.csv"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "quadftc.cli",
            "run",
            "--scenario",
            "paper-fault",
            "--duration",
            "16",
            "--fmu",
            str(quadrotor_fmu),
            "--json",
            str(out),
            "--telemetry",
            str(tel),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    metrics = json.loads(out.read_text())
    for key in (
        "rmse_m",
        "rmse_pre_fault_m",
        "rmse_post_fault_m",
        "max_err_post_fault_m",
        "recovery_time_s",
        "final_err_m",
        "mpc_solves",
        "mpc_fallbacks",
        "mpc_solve_ms_median",
        "mpc_solve_ms_p99",
        "constraints_violated",
    ):
        assert key in metrics, key  # the metrics contract of the JSON output
    assert metrics["mpc_solves"] == 160
    rows = list(csv.DictReader(tel.open()))
    assert len(rows) == 800 and rows[750]["k"] == "750.0"
    assert json.loads(proc.stdout)["status"] == "finished"


def test_unknown_scenario_is_a_clear_error():
    proc = subprocess.run(
        [sys.executable, "-m", "quadftc.cli", "run", "--scenario", "nope"], capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 2 and "unknown scenario 'nope'" in proc.stderr
