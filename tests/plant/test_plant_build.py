"""The built-in FMU: build, cache, validation, and that XML, header and table agree."""

from __future__ import annotations

import re
import subprocess
import sys
import zipfile
from pathlib import Path

from fmpy import read_model_description
from fmpy.validation import validate_fmu

from quadftc.params import TABLE1
from quadftc.plant.build import build_model, quadrotor_spec
from quadftc.plant.fmu_vars import QUADROTOR_VARIABLES
from quadftc.resources import fmu_source_dir


def test_validate_fmu_reports_no_problems(quadrotor_fmu, rigidbody_fmu):
    assert validate_fmu(str(quadrotor_fmu)) == []
    assert validate_fmu(str(rigidbody_fmu)) == []


def test_model_description_matches_the_table_and_table1(quadrotor_fmu):
    md = read_model_description(str(quadrotor_fmu))
    assert md.coSimulation.modelIdentifier == "Quadrotor"
    by_name = {v.name: v for v in md.modelVariables}
    assert [v.name for v in md.modelVariables] == [v.name for v in QUADROTOR_VARIABLES]
    for v in QUADROTOR_VARIABLES:
        x = by_name[v.name]
        assert (x.valueReference, x.causality, x.variability, x.type) == (v.vr, v.causality, v.variability, v.type)
        if v.type == "Real":
            assert x.unit == v.unit, v.name  # every Real carries its unit
    for p in TABLE1:
        assert float(by_name[p.name].start) == p.default and by_name[p.name].unit == p.unit


def test_shipped_sources_and_generated_header_agree(quadrotor_fmu):
    with zipfile.ZipFile(quadrotor_fmu) as zf:
        names = set(zf.namelist())
        header = zf.read("sources/variables.h").decode()
    md = read_model_description(str(quadrotor_fmu))
    (config,) = md.buildConfigurations  # fmpy reads <SourceFiles> into one build configuration
    listed = config.sourceFileSets[0].sourceFiles
    assert listed and all(f"sources/{f}" in names for f in listed)
    assert {"sources/model.h", "sources/config.h", "binaries/linux64/Quadrotor.so"} <= names
    enum = dict(re.findall(r"^\s+(vr_\w+) = (\d+),", header, re.M))
    assert {v.c_name: str(v.vr) for v in QUADROTOR_VARIABLES} == enum
    assert f'#define MODEL_GUID "{md.guid}"' in header


def test_sources_rebuild_with_another_tool(quadrotor_fmu, tmp_path):
    """fmpy's own CMake build compiles the FMU from its sources/ alone ("any FMI tool")."""
    from fmpy import extract
    from fmpy.build import build_platform_binary

    unzipdir = extract(str(quadrotor_fmu), unzipdir=tmp_path / "unzipped")
    lib = Path(unzipdir, "binaries", "linux64", "Quadrotor.so")
    lib.unlink()
    (tmp_path / "cmake-build").mkdir()
    build_platform_binary(unzipdir, build_dir=tmp_path / "cmake-build")
    assert lib.is_file()


def test_cache_is_reused_and_never_in_the_source_tree(fmu_cache, quadrotor_fmu, tmp_path):
    again = build_model(quadrotor_spec(), cache=fmu_cache)
    assert again == quadrotor_fmu
    assert fmu_cache in quadrotor_fmu.parents
    src = fmu_source_dir()
    assert not any(p.suffix in (".so", ".fmu", ".o") or p.name == "variables.h" for p in src.rglob("*"))
    out = build_model(quadrotor_spec(), cache=fmu_cache, out=tmp_path)
    assert out == (tmp_path / "Quadrotor.fmu").resolve() and validate_fmu(str(out)) == []


def test_concurrent_builds_into_one_cache(tmp_path):
    """Two processes building the same FMU at once both succeed and leave one complete file."""
    code = (
        "import sys; from quadftc.plant.build import build_model, quadrotor_spec; "
        "print(build_model(quadrotor_spec(), cache=sys.argv[1], force=True))"
    )
    procs = [
        subprocess.Popen([sys.executable, "-c", code, str(tmp_path)], stdout=subprocess.PIPE, text=True)
        for _ in range(2)
    ]
    outs = [p.communicate(timeout=120)[0].strip() for p in procs]
    assert all(p.returncode == 0 for p in procs)
    assert outs[0] == outs[1]
    assert [p.name for p in (tmp_path / "fmu").iterdir()] == [Path(outs[0]).name]  # no temp leftovers
    assert validate_fmu(outs[0]) == []


def test_cli_build_prints_the_path_last(tmp_path):
    res = subprocess.run(
        [sys.executable, "-m", "quadftc.cli", "fmu", "build", "--out", str(tmp_path / "q.fmu")],
        capture_output=True,
        text=True,
        timeout=120,
        env={**__import__("os").environ, "QUADFTC_CACHE": str(tmp_path / "cache")},
    )
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip().splitlines()[-1] == str((tmp_path / "q.fmu").resolve())
