"""With a token, every state-changing endpoint needs it; FMU uploads are checked before acceptance."""

from __future__ import annotations

import base64
import io
import stat
import zipfile

import httpx
import pytest
from fmpy import read_model_description
from tests.service.helpers import TOKEN, ended, running_server, short_spec, wait_for

from quadftc.plant.build import default_fmu
from quadftc.plant.mapping import ALL_SIGNALS

AUTH = {"Authorization": f"Bearer {TOKEN}"}
UPLOAD_LIMIT = 2 * 1024 * 1024


@pytest.fixture(scope="module")
def guarded(tmp_path_factory):
    data = tmp_path_factory.mktemp("guarded-data")
    with running_server(data, token=TOKEN, max_upload_bytes=UPLOAD_LIMIT) as (url, _):
        yield url


@pytest.fixture
def anon(guarded):
    with httpx.Client(base_url=guarded, timeout=60) as c:
        yield c


@pytest.fixture
def admin(guarded):
    with httpx.Client(base_url=guarded, timeout=60, headers=AUTH) as c:
        yield c


def b64(data: bytes) -> str:
    return base64.b64encode(data).decode()


def test_changes_need_the_token_reads_do_not(anon, admin):
    body = {"spec": short_spec(1.0)}
    for headers in ({}, {"Authorization": "Bearer wrong"}, {"Authorization": f"Basic {TOKEN}"}):
        r = anon.post("/api/runs", json=body, headers=headers)
        assert r.status_code == 401 and r.headers["www-authenticate"] == "Bearer"
    assert anon.get("/api/runs").json() == []

    created = admin.post("/api/runs", json=body)
    assert created.status_code == 201
    run_id = created.json()["id"]
    assert anon.get(f"/api/runs/{run_id}").status_code == 200
    wait_for(anon, run_id, ended)
    assert anon.get(f"/api/runs/{run_id}/telemetry").status_code == 200

    assert anon.post(f"/api/runs/{run_id}/faults", json={"kind": "clear"}).status_code == 401
    assert anon.post(f"/api/runs/{run_id}/stop").status_code == 401
    assert anon.delete(f"/api/runs/{run_id}").status_code == 401
    assert anon.post("/api/plants", json={"name": "x", "fmu_base64": "AAAA"}).status_code == 401
    assert anon.delete("/api/plants/builtin").status_code == 401
    assert admin.delete(f"/api/runs/{run_id}").status_code == 204
    assert anon.get("/api/info").json()["auth"] is True


def test_upload_the_built_in_fmu_with_a_mapping_and_fly_it(admin):
    fmu_names = {v.name for v in read_model_description(str(default_fmu())).modelVariables}
    mapping = {"signals": {name: name for name in ALL_SIGNALS if name in fmu_names}}  # written out, not implied
    raw = default_fmu().read_bytes()
    r = admin.post("/api/plants", json={"name": "my quad", "fmu_base64": b64(raw), "mapping": mapping})
    assert r.status_code == 201, r.text
    plant = r.json()
    assert plant["kind"] == "uploaded" and plant["info"]["model_name"] == "Quadrotor"
    assert plant["info"]["size"] == len(raw) and plant["mapping"] == mapping
    assert plant["id"] in [p["id"] for p in admin.get("/api/plants").json()]

    run = admin.post("/api/runs", json={"spec": short_spec(0.5), "plant": plant["id"]})
    assert run.status_code == 201, run.text
    done = wait_for(admin, run.json()["id"], ended)
    assert done["status"] == "finished", done["error"]
    assert done["plant"] == plant["id"] and done["k"] == 25

    assert admin.delete(f"/api/plants/{plant['id']}").status_code == 204
    assert admin.get(f"/api/plants/{plant['id']}").status_code == 404


def test_upload_without_a_mapping_uses_the_standard_names(admin):
    r = admin.post("/api/plants", json={"name": "identity", "fmu_base64": b64(default_fmu().read_bytes())})
    assert r.status_code == 201, r.text
    assert r.json()["mapping"] is None


def zipped(members: dict[str, bytes], symlinks: dict[str, str] | None = None) -> bytes:
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w") as z:
        for name, data in members.items():
            z.writestr(name, data)
        for name, target in (symlinks or {}).items():
            info = zipfile.ZipInfo(name)
            info.external_attr = (stat.S_IFLNK | 0o777) << 16
            z.writestr(info, target)
    return out.getvalue()


def fmu_with(*extra: tuple[str, bytes], symlinks: dict[str, str] | None = None) -> bytes:
    """The built-in FMU's members plus `extra` ones."""
    with zipfile.ZipFile(default_fmu()) as z:
        members = {i.filename: z.read(i) for i in z.infolist() if not i.is_dir()}
    members.update(dict(extra))
    return zipped(members, symlinks)


REFUSED = [
    ("not base64", "@@@@", "base64"),
    ("not a zip", b64(b"this is not an FMU at all" * 100), "not a zip"),
    ("truncated zip", b64(default_fmu().read_bytes()[:5000]), "zip"),
    ("no model description", b64(zipped({"hello.txt": b"hi"})), "modelDescription.xml"),
    ("path traversal", b64(fmu_with(("../../evil.sh", b"echo owned"))), "path traversal"),
    ("absolute path", b64(fmu_with(("/etc/evil", b"x"))), "absolute"),
    ("windows path", b64(fmu_with(("binaries\\..\\evil", b"x"))), "backslash"),
    ("symlink", b64(fmu_with(symlinks={"resources/passwd": "/etc/passwd"})), "symbolic link"),
    ("broken model description", b64(fmu_with(("modelDescription.xml", b"<fmiModelDescription"))), "FMU refused"),
]


@pytest.mark.parametrize(("what", "payload", "why"), REFUSED, ids=[r[0] for r in REFUSED])
def test_broken_or_unsafe_uploads_are_refused(admin, guarded, what, payload, why):
    before = admin.get("/api/plants").json()
    r = admin.post("/api/plants", json={"name": "bad", "fmu_base64": payload})
    assert r.status_code == 422, r.text
    assert why in r.json()["detail"]
    assert admin.get("/api/plants").json() == before


def test_an_fmu_missing_signals_is_refused_with_the_names(admin):
    mapping = {"signals": {"T1": "T1", "T2": "T2", "T3": "T3", "T4": "T4", "p_x": "no_such_variable"}}
    r = admin.post(
        "/api/plants", json={"name": "partial", "fmu_base64": b64(default_fmu().read_bytes()), "mapping": mapping}
    )
    assert r.status_code == 422
    detail = r.json()["detail"]
    assert "no_such_variable" in detail and "missing state outputs" in detail and "omega_z" in detail
    bad_map = admin.post(
        "/api/plants",
        json={"name": "m", "fmu_base64": b64(default_fmu().read_bytes()), "mapping": {"signals": {"warp_drive": "T1"}}},
    )
    assert bad_map.status_code == 422 and "warp_drive" in bad_map.json()["detail"]


def test_an_oversized_upload_is_refused(admin):
    r = admin.post("/api/plants", json={"name": "big", "fmu_base64": "A" * (3 * UPLOAD_LIMIT)})
    assert r.status_code == 413
