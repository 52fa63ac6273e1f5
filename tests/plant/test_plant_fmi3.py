"""The FMI 3.0 build of the built-in plant: the same model.c behind FMI 3.0 glue, validated by
fmpy, and flying the paper's fault scenario through `quadftc run` with the FMI 2.0 plant's
telemetry, value for value."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
import zipfile

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from quadftc.plant.build import build_model, quadrotor_spec
from quadftc.plant.fmu_vars import QUADROTOR_VARIABLES
from quadftc.plant.interface import InitialState
from quadftc.plant.runner import FmuPlant
from quadftc.sim.telemetry import COLUMNS

FMI3_TYPE = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}
WALL_CLOCK = {"mpc_solve_ms"}  # the only column that measures the machine, not the flight


def test_fmpy_validates_it_and_reads_the_same_table(quadrotor_fmu3):
    assert validate_fmu(str(quadrotor_fmu3)) == []
    md = read_model_description(str(quadrotor_fmu3))
    assert md.fmiVersion == "3.0" and md.coSimulation is not None and md.modelExchange is None
    by_name = {v.name: v for v in md.modelVariables}
    assert by_name["time"].causality == "independent"
    for v in QUADROTOR_VARIABLES:
        got = by_name[v.name]
        assert (got.valueReference, got.type, got.causality) == (v.vr, FMI3_TYPE[v.type], v.causality), v.name
        if v.start is not None and v.type == "Real":
            assert float(got.start) == v.start, v.name
    with zipfile.ZipFile(quadrotor_fmu3) as z:
        names = set(z.namelist())
    assert "binaries/x86_64-linux/Quadrotor.so" in names  # FMI 3.0's platform tuple
    assert {"sources/fmi3Functions.c", "sources/model.c", "sources/buildDescription.xml"} <= names
    assert "sources/fmi2Functions.c" not in names


def test_fmpy_simulates_both_versions_alike(quadrotor_fmu, quadrotor_fmu3):
    # fmpy's own master, the FMU's defaults: a free fall; both builds step the same model.c
    a = simulate_fmu(str(quadrotor_fmu), stop_time=2.0, output_interval=0.02)
    b = simulate_fmu(str(quadrotor_fmu3), stop_time=2.0, output_interval=0.02)
    names = [n for n in a.dtype.names if n in b.dtype.names]
    assert len(names) > 20
    for n in names:
        np.testing.assert_array_equal(a[n], b[n], err_msg=n)


def test_the_runner_steps_both_alike(quadrotor_fmu, quadrotor_fmu3):
    initial = InitialState(p=np.array([1.0, 0.0, 2.0]))
    with FmuPlant(quadrotor_fmu, initial=initial) as p2, FmuPlant(quadrotor_fmu3, initial=initial) as p3:
        assert p3.model_description.fmiVersion == "3.0"
        for k in range(50):
            cmd = np.array([6.5, 6.4, 6.6, 6.5]) + 0.01 * k
            s2, s3 = p2.step(cmd), p3.step(cmd)
            for name in ("p", "v", "q", "omega", "torque", "sigma_tau"):
                np.testing.assert_array_equal(getattr(s2, name), getattr(s3, name), err_msg=name)
        p3.reset()
        assert p3.k == 0 and np.array_equal(p3.state().p, initial.p)


def _run(fmu, tmp_path, tag) -> tuple[np.ndarray, dict]:
    tel, js = tmp_path / f"{tag}.csv", tmp_path / f"{tag}.json"
    proc = subprocess.run(
        [sys.executable, "-m", "quadftc.cli", "run", "--scenario", "paper-fault", "--fmu", str(fmu),
         "--telemetry", str(tel), "--json", str(js)],
        capture_output=True, text=True, timeout=300, check=False,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    rows = list(csv.reader(tel.open()))
    assert tuple(rows[0]) == COLUMNS
    table = np.array([[np.nan if c == "" else float(c) for c in r] for r in rows[1:]])
    return table, json.loads(js.read_text())


@pytest.mark.slow
def test_quadftc_run_flies_the_paper_fault_with_the_same_telemetry(quadrotor_fmu, quadrotor_fmu3, tmp_path):
    t2, m2 = _run(quadrotor_fmu, tmp_path, "fmi2")
    t3, m3 = _run(quadrotor_fmu3, tmp_path, "fmi3")
    assert m3["status"] == "finished" and len(t3) == 1500
    keep = [i for i, c in enumerate(COLUMNS) if c not in WALL_CLOCK]
    np.testing.assert_array_equal(t3[:, keep], t2[:, keep])  # bit for bit: one model.c, one time grid
    assert m3["rmse_m"] == m2["rmse_m"]


def test_cli_builds_fmi3_from_the_sources(tmp_path):
    out = tmp_path / "q3.fmu"
    res = subprocess.run(
        [sys.executable, "-m", "quadftc.cli", "fmu", "build", "--fmi", "3", "--out", str(out)],
        capture_output=True, text=True, timeout=180, check=False,
        env={**os.environ, "QUADFTC_CACHE": str(tmp_path / "cache")},  # a cold cache: really compiled
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip().splitlines()[-1] == str(out.resolve())
    assert validate_fmu(str(out)) == []
    assert read_model_description(str(out)).fmiVersion == "3.0"
    bad = subprocess.run(
        [sys.executable, "-m", "quadftc.cli", "fmu", "build", "--fmi", "1"], capture_output=True, text=True, check=False
    )
    assert bad.returncode == 2 and "invalid choice" in bad.stderr


def test_both_versions_have_their_own_cache_entry(fmu_cache, quadrotor_fmu, quadrotor_fmu3):
    assert quadrotor_fmu != quadrotor_fmu3 and "fmi3" in quadrotor_fmu3.name
    assert build_model(quadrotor_spec(), cache=fmu_cache, fmi=3) == quadrotor_fmu3  # reused, not rebuilt
