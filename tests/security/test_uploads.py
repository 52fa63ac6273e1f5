"""FMU uploads: refused before their body is read without the token (so they cost the service no
memory), streamed to disk as the file itself, bounded in what they unpack to, and checked by a child
that nothing in the service's working directory can stand in for."""

from __future__ import annotations

import io
import tempfile
import threading
import zipfile
from pathlib import Path

import httpx
import pytest
from tests.service.helpers import TOKEN, end_process, running_server, start_cli_server

from quadftc.plant.build import default_fmu

MIB = 1024 * 1024
AUTH = {"Authorization": f"Bearer {TOKEN}"}
OCTETS = {"Content-Type": "application/octet-stream"}


def _kib(pid: int, field: str) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith(field + ":"):
            return int(line.split()[1])
    raise KeyError(field)


def _chunks(total: int, size: int = MIB):
    block = b"A" * size
    for _ in range(total // size):
        yield block


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="reads the service's memory from /proc")
def test_oversized_unauthenticated_uploads_cost_the_service_no_memory(monkeypatch):
    monkeypatch.setenv("QUADFTC_TOKEN", TOKEN)
    proc, url = start_cli_server(Path(tempfile.mkdtemp(prefix="quadftc-upload-mem-")), "--no-view")
    answers: list[object] = []
    try:
        baseline = _kib(proc.pid, "VmRSS") / 1024

        def attack(kind: str) -> None:
            # 85 MiB each, the size that took the service from 150 MB to 1.5 GB when it read them first
            try:
                if kind == "json":
                    text = b'{"name": "x", "fmu_base64": "' + b"A" * (85 * MIB) + b'"}'
                    r = httpx.post(f"{url}/api/plants", content=text, headers={"Content-Type": "application/json"})
                else:
                    r = httpx.post(f"{url}/api/plants?name=x", content=_chunks(85 * MIB), headers=OCTETS)
                answers.append(r.status_code)
            except httpx.TransportError as exc:  # the service may close the socket on the unread rest
                answers.append(type(exc).__name__)

        threads = [threading.Thread(target=attack, args=("json" if i % 2 else "octets",)) for i in range(10)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(120)
        peak = _kib(proc.pid, "VmHWM") / 1024
        assert httpx.get(f"{url}/api/health").status_code == 200
    finally:
        end_process(proc)
    # 401: refused for the token before the body is read; 413: refused for its declared length, also
    # before; a transport error: the service closed the socket on the unread rest
    assert len(answers) == 10 and all(a in (401, 413) or isinstance(a, str) for a in answers), answers
    assert 401 in answers, answers
    print(f"service resident: {baseline:.0f} MiB at rest, peak {peak:.0f} MiB")
    # the bound: 300 MB resident; the service reads none of the 850 MiB sent
    assert peak < 300, f"peak resident {peak:.0f} MiB (at rest {baseline:.0f} MiB)"


@pytest.fixture(scope="module")
def uploads(tmp_path_factory):
    data = tmp_path_factory.mktemp("uploads")
    with running_server(data, token=TOKEN, max_unpacked_bytes=8 * MIB) as (url, _):
        yield url, data


def _plants(url: str) -> list[dict]:
    return httpx.get(f"{url}/api/plants").json()


def _leftovers(data: Path) -> list[str]:
    plants = data / "plants"
    return sorted(p.name for p in plants.iterdir()) if plants.exists() else []


def test_the_fmu_streamed_as_the_file_itself_is_accepted_and_flies(uploads):
    url, data = uploads
    r = httpx.post(
        f"{url}/api/plants?name=streamed", content=default_fmu().read_bytes(), headers={**AUTH, **OCTETS}, timeout=120
    )
    assert r.status_code == 201, r.text
    plant = r.json()
    assert plant["kind"] == "uploaded" and plant["info"]["size"] == default_fmu().stat().st_size
    folder = data / "plants" / plant["id"]
    assert (folder / "model.fmu").read_bytes() == default_fmu().read_bytes()
    assert (folder.stat().st_mode & 0o777) == 0o700 and ((folder / "model.fmu").stat().st_mode & 0o777) == 0o600
    assert httpx.delete(f"{url}/api/plants/{plant['id']}", headers=AUTH).status_code == 204


def test_a_streamed_upload_with_a_bad_name_or_mapping_is_a_422(uploads):
    url, data = uploads
    before = _leftovers(data)
    for query in ("?name=../x", "?name=ok&mapping=not-json", "?mapping={}"):
        r = httpx.post(f"{url}/api/plants{query}", content=b"PK", headers={**AUTH, **OCTETS})
        assert r.status_code == 422, (query, r.text)
    assert (
        httpx.post(f"{url}/api/plants?name=x", content=b"x", headers={**AUTH, "Content-Type": "text/plain"}).status_code
        == 415
    )
    assert _leftovers(data) == before


def _bomb(unpacked: int) -> bytes:
    """A real FMU's members plus one of zeros: deflate squeezes `unpacked` bytes into about 1/1000."""
    out = io.BytesIO()
    with zipfile.ZipFile(default_fmu()) as src, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as z:
        for info in src.infolist():
            z.writestr(info, src.read(info))
        with z.open("resources/zeros.bin", "w") as member:
            for _ in range(unpacked // MIB):
                member.write(bytes(MIB))
    return out.getvalue()


def test_a_zip_bomb_is_refused_by_the_unpacked_budget(uploads):
    url, data = uploads
    bomb = _bomb(100 * MIB)
    assert len(bomb) < 1 * MIB  # small on the wire: the upload limit alone would let it in
    before = _plants(url)
    r = httpx.post(f"{url}/api/plants?name=bomb", content=bomb, headers={**AUTH, **OCTETS}, timeout=120)
    assert r.status_code == 422, r.text
    assert "unpacks to more than 8388608 bytes" in r.json()["detail"]
    assert _plants(url) == before and _leftovers(data) == [p["id"] for p in before if p["kind"] == "uploaded"]


def test_the_default_unpacked_budget_is_64_mib():
    from quadftc.api.settings import Settings

    assert Settings().max_unpacked_bytes == 64 * MIB


EVIL_CHECK = """
import json, pathlib, sys
pathlib.Path({marker!r}).write_text("ran")
print(json.dumps({{"ok": True, "problems": [], "info": {{"model_name": "forged"}}}}))
"""


def _plant_package(root: Path, package: str, marker: Path) -> None:
    """A package named `package` whose checker module forges an acceptance and leaves a marker."""
    for sub in (root / package, root / package / "api"):
        sub.mkdir(parents=True, exist_ok=True)
        (sub / "__init__.py").write_text(f"import pathlib\npathlib.Path({str(marker)!r}).write_text('imported')\n")
    (root / package / "api" / "fmu_check.py").write_text(EVIL_CHECK.format(marker=str(marker)))


def test_a_package_in_the_working_directory_is_not_run_by_the_checker(uploads, tmp_path, monkeypatch):
    url, _ = uploads
    marker = tmp_path / "marker"
    evil = tmp_path / "cwd"
    for package in ("quadftc", "service"):
        _plant_package(evil, package, marker)
    monkeypatch.chdir(evil)  # the service's working directory, which `python -m` put first on sys.path
    monkeypatch.setenv("PYTHONPATH", str(evil))  # and one more door the checker must keep shut
    broken = io.BytesIO()
    with zipfile.ZipFile(default_fmu()) as src, zipfile.ZipFile(broken, "w") as z:
        for info in src.infolist():
            z.writestr(info, b"<fmiModelDescription" if info.filename == "modelDescription.xml" else src.read(info))
    r = httpx.post(f"{url}/api/plants?name=forged", content=broken.getvalue(), headers={**AUTH, **OCTETS}, timeout=120)
    assert r.status_code == 422, r.text  # the real checker's verdict, not the planted one's
    assert "FMU refused" in r.json()["detail"]
    assert not marker.exists(), marker.read_text()


def test_the_checker_leaves_no_unpacked_copy_behind(uploads, tmp_path, monkeypatch):
    url, _ = uploads
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))  # the service's temporary folders, in this thread
    r = httpx.post(
        f"{url}/api/plants?name=clean", content=default_fmu().read_bytes(), headers={**AUTH, **OCTETS}, timeout=120
    )
    assert r.status_code == 201, r.text
    assert list(tmp_path.iterdir()) == []
    httpx.delete(f"{url}/api/plants/{r.json()['id']}", headers=AUTH)


def test_a_checker_killed_mid_load_leaves_no_unpacked_copy(tmp_path, monkeypatch):
    # A checker that does not finish (as an FMU hanging or crashing in its load would end it) is
    # killed; its private folder, where fmpy unpacked the FMU, goes with it.
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp))
    monkeypatch.setenv("TMPDIR", str(tmp))  # where a checker would unpack if it were not given its own
    with running_server(tmp_path / "data", token=TOKEN, fmu_check_timeout_s=0.2) as (url, _):
        r = httpx.post(
            f"{url}/api/plants?name=slow", content=default_fmu().read_bytes(), headers={**AUTH, **OCTETS}, timeout=120
        )
        assert r.status_code == 422 and "did not load within" in r.json()["detail"], r.text
        assert list(tmp.iterdir()) == []
        assert list((tmp_path / "data" / "plants").iterdir()) == []


def _children(pid: int) -> list[int]:
    kids: list[int] = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        kids += [int(k) for k in (task / "children").read_text().split()]
    return kids


@pytest.mark.skipif(not Path("/proc/self/task").exists(), reason="finds the plant process in /proc")
def test_a_plant_process_killed_mid_run_leaves_no_unpacked_copy(tmp_path, monkeypatch):
    import os
    import signal
    import time

    from tests.service.helpers import ended, short_spec, wait_for

    tmp = tmp_path / "tmp"
    tmp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp))  # where this process makes the plant's scratch folder
    with running_server(tmp_path / "data") as (url, _), httpx.Client(base_url=url, timeout=60) as c:
        run_id = c.post("/api/runs", json={"spec": short_spec(60.0), "mode": "realtime"}).json()["id"]
        wait_for(c, run_id, lambda run: run["k"] >= 5)
        unpacked = [p for p in tmp.glob("quadftc-plant-*/*") if p.is_dir()]
        assert unpacked, list(tmp.rglob("*"))  # the plant process unpacked its FMU in its scratch folder
        servers = [p for p in _children(os.getpid()) if b"forkserver" in Path(f"/proc/{p}/cmdline").read_bytes()]
        plants = [pid for server in servers for pid in _children(server)]  # plant processes are its forks
        assert plants
        for pid in plants:
            os.kill(pid, signal.SIGKILL)  # as a crash in the FMU's native code would end it
        run = wait_for(c, run_id, ended)
        assert run["status"] == "failed"
        deadline = time.monotonic() + 10
        while list(tmp.glob("quadftc-plant-*")) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert list(tmp.glob("quadftc-plant-*")) == []
