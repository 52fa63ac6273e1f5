"""Live streams end cleanly: a client that goes away, or a service shut down under it (the stream's
generator must not be closed while it still runs in a cancelled task)."""

from __future__ import annotations

import signal
import subprocess
import time

import httpx
from tests.service.helpers import REPO, serve_command
from websockets.sync.client import connect


def test_clients_leaving_and_a_sigterm_with_streams_open_log_no_traceback(tmp_path):
    log = tmp_path / "serve.log"
    with log.open("w") as out:
        proc = subprocess.Popen(
            serve_command(tmp_path / "data", "--no-view"),
            cwd=REPO,
            stdout=out,
            stderr=subprocess.STDOUT,
        )
    try:
        deadline = time.monotonic() + 60
        while "quadftc: serving on " not in log.read_text():
            assert proc.poll() is None and time.monotonic() < deadline, log.read_text()
            time.sleep(0.05)
        url = next(line for line in log.read_text().splitlines() if line.startswith("quadftc: serving on ")).split()[-1]
        run = httpx.post(
            f"{url}/api/runs", json={"scenario": "paper-nominal", "mode": "realtime", "speed": 1}, timeout=30
        ).json()
        ws_url = "ws" + url[len("http") :] + f"/api/runs/{run['id']}/stream"
        for _ in range(3):  # clients that leave while the stream waits for the next row
            with connect(ws_url, open_timeout=30) as ws:
                assert '"hello"' in ws.recv(timeout=30)
        with connect(ws_url, open_timeout=30) as ws:
            assert '"hello"' in ws.recv(timeout=30)
            assert httpx.get(f"{url}/api/runs/{run['id']}", timeout=30).status_code == 200  # disconnects handled
            proc.send_signal(signal.SIGTERM)
            assert proc.wait(60) in (0, -signal.SIGTERM)  # a clean exit, or re-raised as the signal
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    text = log.read_text()
    assert "Traceback" not in text and "already running" not in text, text[-3000:]
