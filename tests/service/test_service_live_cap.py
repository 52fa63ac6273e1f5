"""The live-run cap: a setting (default 20) that `quadftc serve --max-live-runs` sets, reported by
/api/info and enforced by POST /api/runs with a 409 that says why."""

from __future__ import annotations

import argparse
import subprocess
import sys

import httpx
import pytest
from tests.service.helpers import REPO, end_process, ended, short_spec, start_cli_server, wait_for

from quadftc.api.settings import Settings
from quadftc.cli import serve


def test_the_default_cap_holds_twenty_runs_and_the_help_says_so(monkeypatch, tmp_path):
    monkeypatch.delenv("QUADFTC_MAX_LIVE_RUNS", raising=False)
    monkeypatch.setenv("QUADFTC_CONFIG", str(tmp_path / "absent.toml"))
    default = Settings().max_live_runs
    assert default >= 20
    parser = argparse.ArgumentParser()
    serve.configure(parser)
    flag = next(a for a in parser._actions if a.dest == "max_live_runs")
    assert flag.help is not None and f"default {default}," in flag.help  # the setting's own default


@pytest.mark.parametrize(
    "value, why", [("0", "0 runs: give 1 to 256"), ("257", "257 runs"), ("x", "not a whole number")]
)
def test_a_wrong_cap_is_a_one_line_usage_error(value, why):
    cmd = [sys.executable, "-m", "quadftc.cli", "serve", "--max-live-runs", value, "--no-view"]
    done = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert why in done.stderr and "Traceback" not in done.stderr, done.stderr


@pytest.mark.slow
def test_serve_flag_sets_the_cap_and_a_run_beyond_it_is_refused(tmp_path):
    proc, url = start_cli_server(tmp_path, "--max-live-runs", "2")
    try:
        with httpx.Client(base_url=url, timeout=60) as c:
            assert c.get("/api/info").json()["max_live_runs"] == 2
            body = {"spec": short_spec(60.0), "mode": "realtime"}
            ids = [c.post("/api/runs", json=body).json()["id"] for _ in range(2)]
            refused = c.post("/api/runs", json=body)
            assert refused.status_code == 409
            assert "2 runs are flying" in refused.json()["detail"], refused.json()
            for run_id in ids:
                c.post(f"/api/runs/{run_id}/stop")
            for run_id in ids:
                wait_for(c, run_id, ended, timeout=60)
            again = c.post("/api/runs", json={"spec": short_spec(0.2)})  # room again once they ended
            assert again.status_code == 201, again.text
            wait_for(c, again.json()["id"], ended, timeout=60)
    finally:
        end_process(proc)
