"""The three ways out, as a user takes them: GET /telemetry?format=mcap of a real service over a
socket, `quadftc export` against that service's data directory while it runs, and `quadftc run
--mcap`; each file read back with the mcap reader and compared with the CSV of the same run."""

from __future__ import annotations

import json
import subprocess
import sys

import httpx
import pytest
from tests.export.mcap_read import assert_same_table, read_messages, table_from_csv, table_from_mcap
from tests.service.helpers import ended, running_server, short_spec, wait_for

FAULT = {"kind": "rotor_bias", "rotor": 2, "bias_n": 0.5, "at_s": 1.0}


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "quadftc.cli", *args], capture_output=True, text=True, timeout=120, check=False
    )


@pytest.fixture(scope="module")
def served_run(tmp_path_factory):
    """A service on its own data directory, with one finished 2 s run that has a fault event."""
    data = tmp_path_factory.mktemp("export-data")
    with running_server(data) as (url, _), httpx.Client(base_url=url, timeout=60) as client:
        r = client.post("/api/runs", json={"spec": short_spec(2.0), "faults": [FAULT]})
        assert r.status_code == 201, r.text
        run = wait_for(client, r.json()["id"], ended)
        assert run["status"] == "finished"
        yield client, data, run["id"]


def test_api_mcap_equals_api_csv(served_run):
    client, _, run_id = served_run
    mcap = client.get(f"/api/runs/{run_id}/telemetry", params={"format": "mcap"})
    assert mcap.status_code == 200 and mcap.headers["content-type"] == "application/x-mcap"
    assert f'filename="{run_id}.mcap"' in mcap.headers["content-disposition"]
    csv_text = client.get(f"/api/runs/{run_id}/telemetry", params={"format": "csv"}).text
    table = table_from_mcap(mcap.content)
    assert len(table) == 100  # 2 s at Δ = 0.02 s
    assert_same_table(table, table_from_csv(csv_text))
    (log,) = [m for _, m in read_messages(mcap.content)["/events"]]
    assert log["message"] == "k=50: rotor 2 bias +0.50 N" and log["name"] == "quadftc/scenario"


def test_api_mcap_range_and_unknown_run(served_run):
    client, _, run_id = served_run
    part = client.get(f"/api/runs/{run_id}/telemetry", params={"format": "mcap", "start": 60, "limit": 10})
    assert part.status_code == 200
    table = table_from_mcap(part.content)
    assert table[:, 0].tolist() == list(range(60, 70))
    assert read_messages(part.content).get("/events", []) == []  # the fault acted at k = 50, before the range
    missing = client.get("/api/runs/nope/telemetry", params={"format": "mcap"})
    assert missing.status_code == 404


@pytest.mark.parametrize("fmt", ["mcap", "csv", "json"])
def test_cli_export_while_the_service_runs(served_run, tmp_path, fmt):
    client, data, run_id = served_run
    out = tmp_path / f"run.{fmt}"
    proc = _cli("export", run_id, "--format", fmt, "--out", str(out), "--data", str(data))
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip().splitlines()[-1] == str(out)
    expected = table_from_csv(client.get(f"/api/runs/{run_id}/telemetry", params={"format": "csv"}).text)
    if fmt == "mcap":
        assert_same_table(table_from_mcap(out.read_bytes()), expected)
    elif fmt == "csv":
        assert_same_table(table_from_csv(out.read_text()), expected)
    else:
        doc = json.loads(out.read_text())
        assert doc["run_id"] == run_id and doc["status"] == "finished" and len(doc["rows"]) == len(expected)
        assert doc["rows"][-1]["p_z"] == expected[-1, doc["columns"].index("p_z")]
        assert [e["kind"] for e in doc["events"]] == ["rotor_bias"]
        assert doc["metrics"]["rmse_m"] == client.get(f"/api/runs/{run_id}").json()["metrics"]["rmse_m"]


def test_cli_export_refusals_say_why(served_run, tmp_path):
    _, data, _ = served_run
    unknown = _cli("export", "nope", "--data", str(data), "--out", str(tmp_path / "x.mcap"))
    assert unknown.returncode == 2 and "no run 'nope'" in unknown.stderr and "Traceback" not in unknown.stderr
    empty = _cli("export", "nope", "--data", str(tmp_path / "empty"))
    assert empty.returncode == 2 and "no quadftc data in" in empty.stderr
    assert not (tmp_path / "x.mcap").exists()


def test_run_writes_mcap(tmp_path, quadrotor_fmu):
    mcap, tel = tmp_path / "run.mcap", tmp_path / "run.csv"
    proc = _cli(
        "run", "--scenario", "paper-fault", "--duration", "16", "--fmu", str(quadrotor_fmu),
        "--mcap", str(mcap), "--telemetry", str(tel),
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert_same_table(table_from_mcap(mcap.read_bytes()), table_from_csv(tel.read_text()))
    logs = [m["message"] for _, m in read_messages(mcap.read_bytes())["/events"]]
    assert logs[0] == "k=750: rotor 1 bias +1.00 N" and len(logs) == 3


@pytest.mark.parametrize("fmt", ["mcap", "csv"])
def test_cli_export_to_a_pipe(served_run, fmt):
    client, data, run_id = served_run
    cmd = [sys.executable, "-m", "quadftc.cli", "export", run_id, "--format", fmt, "--out", "-", "--data", str(data)]
    whole = subprocess.run(cmd, capture_output=True, timeout=120, check=False)  # a pipe: no seeking
    assert whole.returncode == 0, whole.stderr
    expected = table_from_csv(client.get(f"/api/runs/{run_id}/telemetry", params={"format": "csv"}).text)
    got = table_from_mcap(whole.stdout) if fmt == "mcap" else table_from_csv(whole.stdout.decode())
    assert_same_table(got, expected)
    # a reader that leaves early (`| head`): the export is still writing, more than a pipe holds
    # (64 KiB) in the MCAP case, and ends without an error of its own
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert proc.stdout.read(8) == (b"\x89MCAP0\r\n" if fmt == "mcap" else b"k,t,p_x,")
    proc.stdout.close()
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 0 and b"Traceback" not in stderr, stderr
