"""Faults of the system itself, through the service's default engine (each run's plant node in a
process of its own over Zenoh): the plant process killed mid-run, an FMU whose doStep errors, and
malformed FMUs (loaded through FmuPlant and uploaded). Each ends in the documented behaviour, and
every row the service had served before the failure is still served after it."""

from __future__ import annotations

import base64
import io
import os
import re
import signal
import time
import tomllib
import zipfile
from pathlib import Path

import httpx
import pytest
from tests.service.helpers import TOKEN, ended, running_server, short_spec, wait_for

from quadftc.plant.build import default_fmu
from quadftc.plant.interface import PlantError
from quadftc.plant.runner import FmuPlant

AUTH = {"Authorization": f"Bearer {TOKEN}"}


def plant_children() -> set[int]:
    """PIDs of the plant nodes the service (this process) started: the children of its
    multiprocessing fork server (the plant processes are forks of it)."""
    procs = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            cmdline = (entry / "cmdline").read_bytes()
        except OSError:
            continue
        procs[int(entry.name)] = (int(stat.rsplit(")", 1)[1].split()[1]), cmdline)
    servers = {pid for pid, (ppid, cmd) in procs.items() if ppid == os.getpid() and b"forkserver" in cmd}
    return {pid for pid, (ppid, _) in procs.items() if ppid in servers}


def rows(c: httpx.Client, run_id: str) -> list[dict]:
    return c.get(f"/api/runs/{run_id}/telemetry", params={"limit": 10_000}).json()["rows"]


@pytest.mark.realtime
def test_a_plant_process_that_crashes_mid_run_fails_the_run_says_so_and_keeps_every_row_served(tmp_path):
    with running_server(tmp_path) as (url, _), httpx.Client(base_url=url, timeout=60) as c:
        before = plant_children()
        run_id = c.post("/api/runs", json={"spec": short_spec(60.0), "mode": "realtime"}).json()["id"]
        wait_for(c, run_id, lambda r: r["k"] >= 60)
        mine = plant_children() - before
        assert len(mine) == 1, mine  # the run's plant node, in a process of its own
        served = rows(c, run_id)
        os.kill(mine.pop(), signal.SIGSEGV)  # as a crash in the FMU's native code ends it
        t_kill = time.monotonic()
        run = wait_for(c, run_id, ended, timeout=30)
        detected_s = time.monotonic() - t_kill
        after = rows(c, run_id)
        events = c.get(f"/api/runs/{run_id}/events").json()
        assert c.get("/api/health").json() == {"status": "ok"}  # the service lives on
        again = c.post("/api/runs", json={"spec": short_spec(0.5)}).json()["id"]  # and flies the next run
        assert wait_for(c, again, ended)["status"] == "finished"
    # what ended it, as a plant process that dies at start says (not only "plant_lost")
    assert (
        run["status"] == "failed" and run["error"] == "the plant process ended while the run flew (killed by SIGSEGV)"
    )
    assert detected_s < 5.0  # liveliness drops with the TCP link: ~immediate; 5 s for a loaded box
    assert after[: len(served)] == served and len(after) == run["k"] >= len(served)  # nothing served is lost
    assert events[-1]["kind"] == "run_failed" and events[-1]["params"]["reason"] == run["error"]


def failing_fmu(cache: Path, fail_time: float, parameter: str = "fail_time") -> bytes:
    """The RigidBodyWrench test FMU built with another default for its fail_time parameter (the
    compiled default, not only the XML start value): its doStep errors from that time on (with
    parameter crash_time: it kills its process then)."""
    from dataclasses import replace

    from tests.conftest import RIGIDBODY_SPEC, _rigidbody_rows

    from quadftc.plant.build import build_model
    from quadftc.plant.fmu_vars import make_table

    rows = [(r[0], r[1], r[2], fail_time, *r[4:]) if r[0] == parameter else r for r in _rigidbody_rows()]
    return build_model(replace(RIGIDBODY_SPEC, variables=make_table(rows)), cache=cache).read_bytes()


def test_an_fmu_whose_do_step_errors_fails_the_run_with_its_message_and_keeps_the_rows(
    tmp_path, fmu_cache, rigidbody_mapping
):
    mapping = tomllib.loads(rigidbody_mapping.read_text())
    mapping.pop("description", None)
    with running_server(tmp_path, token=TOKEN) as (url, _), httpx.Client(base_url=url, headers=AUTH, timeout=120) as c:
        up = c.post(
            "/api/plants",
            json={
                "name": "fails at 0.5 s",
                "mapping": mapping,
                "fmu_base64": base64.b64encode(failing_fmu(fmu_cache, 0.5)).decode(),
            },
        )
        assert up.status_code == 201, up.text
        run_id = c.post("/api/runs", json={"spec": short_spec(2.0), "plant": up.json()["id"]}).json()["id"]
        run = wait_for(c, run_id, ended)
        served = rows(c, run_id)
        ok = c.post("/api/runs", json={"spec": short_spec(0.5)}).json()["id"]
        assert wait_for(c, ok, ended)["status"] == "finished"  # the service and its other plants fly on
    assert run["status"] == "failed" and "plant_error" in run["error"] and "fail_time" in run["error"], run["error"]
    # every state up to t = 0.5 s recorded (26 rows, k = 0..25); the step from 0.5 s is the one that failed
    assert run["k"] == len(served) == 26 and served[-1]["k"] == 25


def test_an_fmu_whose_do_step_crashes_its_process_fails_the_run_saying_so(tmp_path, fmu_cache, rigidbody_mapping):
    mapping = tomllib.loads(rigidbody_mapping.read_text())
    mapping.pop("description", None)
    fmu = failing_fmu(fmu_cache, 0.5, "crash_time")
    with running_server(tmp_path, token=TOKEN) as (url, _), httpx.Client(base_url=url, headers=AUTH, timeout=120) as c:
        body = {"name": "crashes at 0.5 s", "mapping": mapping, "fmu_base64": base64.b64encode(fmu).decode()}
        up = c.post("/api/plants", json=body)
        assert up.status_code == 201, up.text  # the check loads it, and no step is flown there
        run_id = c.post("/api/runs", json={"spec": short_spec(2.0), "plant": up.json()["id"]}).json()["id"]
        run = wait_for(c, run_id, ended)
        served = rows(c, run_id)
    # the process the FMU's native code killed, in the run's words (it once read only plant_lost)
    assert (
        run["status"] == "failed" and run["error"] == "the plant process ended while the run flew (killed by SIGSEGV)"
    )
    assert run["k"] == len(served) == 26  # every state up to t = 0.5 s, as for an FMU that errors there


# -- malformed FMUs --------------------------------------------------------------------------------


def rebuilt(members_change) -> bytes:
    with zipfile.ZipFile(default_fmu()) as z:
        members = {i.filename: z.read(i) for i in z.infolist() if not i.is_dir()}
    members = members_change(members)
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w") as z:
        for name, data in members.items():
            z.writestr(name, data)
    return out.getvalue()


def _no_binary(m):
    return {n: d for n, d in m.items() if not n.startswith("binaries/")}


def _other_platform(m):
    return {n.replace("binaries/linux64/", "binaries/darwin64/").replace(".so", ".dylib"): d for n, d in m.items()}


def _bad_xml(m):
    return {**m, "modelDescription.xml": b"<fmiModelDescription fmiVersion='2.0'><oops"}


MALFORMED = {
    "bad XML": (lambda: rebuilt(_bad_xml), r"modelDescription|XML|xml|syntax"),
    "missing binary": (lambda: rebuilt(_no_binary), r"binar|shared library|linux64|\.so"),
    "wrong platform": (lambda: rebuilt(_other_platform), r"binar|platform|linux64|\.so"),
    "truncated zip": (lambda: default_fmu().read_bytes()[:4000], r"zip|archive|FMU"),
}


@pytest.mark.parametrize("what", list(MALFORMED))
def test_a_malformed_fmu_is_a_clear_plant_error(tmp_path, what):
    make, why = MALFORMED[what]
    path = tmp_path / "bad.fmu"
    path.write_bytes(make())
    with pytest.raises(PlantError) as err:
        FmuPlant(path)
    assert re.search(why, str(err.value)), str(err.value)


@pytest.fixture(scope="module")
def guarded(tmp_path_factory):
    with running_server(tmp_path_factory.mktemp("malformed-data"), token=TOKEN) as (url, _):
        yield url


@pytest.mark.parametrize("what", list(MALFORMED))
def test_a_malformed_fmu_upload_is_a_422_with_the_reason(guarded, what):
    make, why = MALFORMED[what]
    with httpx.Client(base_url=guarded, headers=AUTH, timeout=120) as c:
        r = c.post("/api/plants", json={"name": "bad", "fmu_base64": base64.b64encode(make()).decode()})
        assert r.status_code == 422, r.text
        assert re.search(why, r.json()["detail"]), r.json()["detail"]
        assert [p["id"] for p in c.get("/api/plants").json()] == ["builtin"]  # nothing kept
