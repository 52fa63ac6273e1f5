"""Durability: data survive a restart; SIGTERM stops runs cleanly; a killed service loses at most ~1 s;
`quadftc demo` starts the paper's fault scenario in real time and says where to look."""

from __future__ import annotations

import signal
import socket
import subprocess
import sys

import httpx
import pytest
from tests.service.helpers import REPO, end_process, ended, running_server, short_spec, start_cli_server, wait_for

pytestmark = pytest.mark.slow  # each test starts and stops `quadftc serve` processes


def snapshot(c: httpx.Client, run_id: str) -> tuple:
    run = c.get(f"/api/runs/{run_id}").json()
    return (
        run,
        c.get(f"/api/runs/{run_id}/telemetry", params={"format": "csv"}).text,
        c.get(f"/api/runs/{run_id}/events").json(),
    )


def test_runs_survive_a_restart(tmp_path):
    with running_server(tmp_path) as (url, _), httpx.Client(base_url=url, timeout=60) as c:
        done = c.post(
            "/api/runs",
            json={
                "spec": short_spec(1.0, faults=[{"kind": "rotor_loe", "rotor": 2, "effectiveness": 0.8, "at_s": 0.5}])
            },
        ).json()["id"]
        wait_for(c, done, ended)
        stopped = c.post("/api/runs", json={"spec": short_spec(60.0), "mode": "realtime", "speed": 2}).json()["id"]
        wait_for(c, stopped, lambda r: r["k"] >= 10)
        assert c.post(f"/api/runs/{stopped}/faults", json={"kind": "clear"}).status_code == 201
        assert c.post(f"/api/runs/{stopped}/stop").json()["status"] == "stopped"
        before = {i: snapshot(c, i) for i in (done, stopped)}

    with running_server(tmp_path) as (url, _), httpx.Client(base_url=url, timeout=60) as c:
        assert [r["id"] for r in c.get("/api/runs").json()] == [done, stopped]
        for run_id, (run, csv_text, events) in before.items():
            assert snapshot(c, run_id) == (run, csv_text, events)
        assert before[done][0]["status"] == "finished" and before[done][0]["metrics"]["rmse_m"] is not None
        assert before[done][2][0]["kind"] == "rotor_loe" and before[done][2][0]["k"] == 25
        run, csv_text, events = before[stopped]
        assert run["error"] is None and csv_text.count("\n") == run["k"] + 1  # header + every row
        assert [e["source"] for e in events] == ["api"]


def test_sigterm_stops_runs_flushes_and_frees_the_port(tmp_path):
    proc, url = start_cli_server(tmp_path)
    port = int(url.rsplit(":", 1)[1])
    with httpx.Client(base_url=url, timeout=60) as c:
        run_id = c.post("/api/runs", json={"spec": short_spec(60.0), "mode": "realtime"}).json()["id"]
        wait_for(c, run_id, lambda r: r["k"] >= 60)
    assert end_process(proc, signal.SIGTERM) in (0, -signal.SIGTERM)

    with socket.socket() as s:  # the port is free again
        s.bind(("127.0.0.1", port))
    with running_server(tmp_path) as (url, _), httpx.Client(base_url=url, timeout=60) as c:
        run = c.get(f"/api/runs/{run_id}").json()
        assert run["status"] == "stopped" and run["error"] == "service shutting down"
        assert run["k"] >= 60 and run["metrics"]["sim_time_s"] == (run["k"] - 1) * 0.02
        assert c.get(f"/api/runs/{run_id}/telemetry").json()["total"] == run["k"]


@pytest.mark.realtime
def test_a_killed_service_loses_at_most_the_last_second(tmp_path):
    proc, url = start_cli_server(tmp_path)
    with httpx.Client(base_url=url, timeout=60) as c:
        run_id = c.post("/api/runs", json={"spec": short_spec(60.0), "mode": "realtime"}).json()["id"]
        seen = wait_for(c, run_id, lambda r: r["k"] >= 120)["k"]
    end_process(proc, signal.SIGKILL)

    with running_server(tmp_path) as (url, _), httpx.Client(base_url=url, timeout=60) as c:
        run = c.get(f"/api/runs/{run_id}").json()
        assert run["status"] == "failed" and run["error"] == "service restarted"
        total = c.get(f"/api/runs/{run_id}/telemetry").json()["total"]
        assert total >= seen - 50  # 50 rows = 1 s in real time: the batch not yet written
        assert run["k"] == total
        last = c.get(f"/api/runs/{run_id}/events").json()[-1]
        assert last["kind"] == "run_failed" and last["params"] == {"reason": "service restarted"}


@pytest.mark.realtime
def test_demo_flies_the_paper_fault_in_real_time_and_prints_where_to_look(tmp_path):
    cmd = [sys.executable, "-m", "quadftc.cli", "demo", "--port", "0", "--viser-port", "0", "--data", str(tmp_path)]
    demo = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        lines, before = [], []
        for line in demo.stdout:  # from the start-up line to the data directory's
            if lines or line.startswith("quadftc: serving on "):
                lines.append(line.strip())
            else:
                before.append(line)
            if lines and line.strip().startswith("data"):
                break
        url = lines[0].removeprefix("quadftc: serving on ")
        # the one address to open is the service's: the 3D view's own server (a private loopback
        # port behind /view/) is not announced by viser's banner nor by its websockets log line
        elsewhere = [line for line in before if ("http://" in line or "ws://" in line) and url not in line]
        assert not elsewhere, elsewhere
        last_word = {line.split()[0]: line.split()[-1] for line in lines[1:]}
        assert last_word["API"] == f"{url}/docs" and last_word["live"].endswith("/stream")
        with httpx.Client(timeout=60) as c:
            run = c.get(last_word["run"]).json()
            assert c.get(f"{url}/view/").status_code == 200  # the proxy asks the view's own server
        assert (run["name"], run["mode"]) == ("paper-fault", "realtime")
        assert run["status"] in ("created", "running")
    finally:
        demo.send_signal(signal.SIGINT)
        rest = demo.communicate(timeout=60)[0]
    private = [line for line in rest.splitlines() if ("http://" in line or "ws://" in line) and url not in line]
    assert not private, private  # nor by the proxy's requests to it, once the view is opened


def test_a_second_service_on_the_same_data_directory_is_refused(tmp_path):
    with running_server(tmp_path) as (url, _):
        with pytest.raises(RuntimeError, match="did not start"):
            with running_server(tmp_path):
                pass
        assert httpx.get(f"{url}/api/health").json() == {"status": "ok"}  # the first one is untouched
