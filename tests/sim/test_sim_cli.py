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


def test_run_on_an_fmu_models_the_vehicle_its_mapping_sets(tmp_path, quadrotor_fmu):
    from fmpy import read_model_description

    from quadftc.params import QuadrotorParams
    from quadftc.plant import mapping as sig

    heavier = round(QuadrotorParams().m * 1.05, 6)  # 5 % heavier [kg]
    names = {v.name for v in read_model_description(str(quadrotor_fmu)).modelVariables}
    signals = (*sig.ROTOR_COMMANDS, *sig.STATE, *sig.INITIAL_STATE, *sig.PARAMETERS)
    mapping = tmp_path / "heavier.json"
    mapping.write_text(json.dumps({"signals": {s: s for s in signals if s in names}, "parameters": {"m": heavier}}))
    out = tmp_path / "m.json"
    cmd = [sys.executable, "-m", "quadftc.cli", "run", "--scenario", "paper-nominal", "--duration", "8"]
    cmd += ["--fmu", str(quadrotor_fmu), "--mapping", str(mapping), "--json", str(out)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    metrics = json.loads(out.read_text())
    vehicle = metrics["vehicle"]
    assert vehicle["m"] == heavier and vehicle["source"]["m"] == "fmu"  # the FMU flies the mapping's value
    assert vehicle["Ixx"] == QuadrotorParams().Ixx and vehicle["source"]["Ixx"] == "fmu"  # its start value
    assert vehicle["mpc"] == "interpreted"  # the compiled solver holds Table 1's mass
    # Measured over these 8 s: RMSE 4.2 mm with its own mass, 34 mm with the Table 1 mass on the
    # same plant (0.19 m over the whole 30 s). 1 cm separates the two.
    assert metrics["rmse_m"] < 0.01, metrics["rmse_m"]


def test_a_fault_or_start_the_fmu_cannot_take_is_refused_before_the_flight(tmp_path, quadrotor_fmu):
    from quadftc.plant import mapping as sig

    # rotor commands and the state only: no wind or mass-rate inputs; one with the start, one without
    signals = (*sig.ROTOR_COMMANDS, *sig.STATE)
    rotors, no_start = tmp_path / "rotors.json", tmp_path / "no-start.json"
    rotors.write_text(json.dumps({"signals": {s: s for s in (*signals, *sig.INITIAL_STATE)}}))
    no_start.write_text(json.dumps({"signals": {s: s for s in signals}}))
    out = tmp_path / "m.json"
    for mapping, scenario, refused in (
        (rotors, "gust", "a gust fault cannot be applied to plant 'Quadrotor-"),  # at 15 s it once failed the run
        (rotors, "mass-drop", "a mass_rate fault cannot be applied to plant 'Quadrotor-"),
        (no_start, "paper-nominal", "plant 'Quadrotor-"),
    ):
        cmd = [sys.executable, "-m", "quadftc.cli", "run", "--fmu", str(quadrotor_fmu), "--mapping", str(mapping)]
        proc = subprocess.run([*cmd, "--scenario", scenario, "--json", str(out)], capture_output=True, text=True)
        assert proc.returncode == 2, proc.stderr
        assert proc.stderr.startswith(f"quadftc run: {refused}") and len(proc.stderr.splitlines()) == 1, proc.stderr
        assert "it has no" in proc.stderr and "--mapping" in proc.stderr  # what it lacks, what to do
        assert proc.stdout == "" and not out.exists()  # nothing was flown
    assert "cannot start this run: it has no initial-state parameters for p0_x = 11, p0_z = 20" in proc.stderr
