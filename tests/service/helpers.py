"""Helpers of the service tests: a real uvicorn server in a thread, `quadftc serve` in a child, polling."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from contextlib import contextmanager
from pathlib import Path

import httpx

from quadftc.api.server import make_server
from quadftc.api.settings import Settings

TOKEN = "s3cret-test-token"
REPO = Path(__file__).resolve().parents[2]


@contextmanager
def running_server(data_dir: Path, app_options: dict | None = None, **settings):
    """A real uvicorn server in a thread on 127.0.0.1:<free port>; yields (base URL, server).
    app_options go to create_app (e.g. engine_factory)."""
    s = Settings(data_dir=data_dir, port=0, viser_port=None, **settings)
    server = make_server(s, log_level="warning", **(app_options or {}))

    def run() -> None:
        try:
            server.run()
        except SystemExit:  # uvicorn exits when start-up fails; the caller sees `started` stay False
            pass

    thread = threading.Thread(target=run, name="test-uvicorn", daemon=True)
    thread.start()
    deadline = time.monotonic() + 30
    while not server.started:
        if not thread.is_alive() or time.monotonic() > deadline:
            raise RuntimeError("the test server did not start")
        time.sleep(0.01)
    try:
        yield server.url, server
    finally:
        server.should_exit = True
        thread.join(60)
        assert not thread.is_alive(), "the test server did not shut down"


def wait_for(client: httpx.Client, run_id: str, done, timeout: float = 120.0) -> dict:
    """Poll GET /api/runs/{id} until done(run) holds; the run."""
    deadline = time.monotonic() + timeout
    while True:
        run = client.get(f"/api/runs/{run_id}").json()
        if done(run):
            return run
        if time.monotonic() > deadline:
            raise AssertionError(f"run {run_id} never reached the expected state: {run}")
        time.sleep(0.02)


def ended(run: dict) -> bool:
    return run["status"] in ("finished", "stopped", "failed", "lost")


def short_spec(duration_s: float = 2.0, **changes) -> dict:
    """A short hover (cheap to fly: the tests share two cores)."""
    spec = {
        "name": "test-hover",
        "duration_s": duration_s,
        "reference": {"kind": "hover", "center": [0.0, 0.0, 1.0]},
        "initial": {"p": [0.0, 0.0, 1.0], "v": [0.0, 0.0, 0.0]},
    }
    spec.update(changes)
    return spec


def serve_command(data_dir: Path, *extra: str) -> list[str]:
    """The command line of `quadftc serve` on a free port, keeping its data in `data_dir`."""
    return [sys.executable, "-m", "quadftc.cli", "serve", "--port", "0", "--data", str(data_dir), *extra]


def start_cli_server(data_dir: Path, *extra: str, token: str | None = None) -> tuple[subprocess.Popen, str]:
    """`quadftc serve --port 0` in a child process (with `token` as its API token, if given);
    (process, base URL read from its start-up line)."""
    cmd = serve_command(data_dir, "--viser-port", "0", *extra)
    env = {**os.environ, "QUADFTC_TOKEN": token} if token else None
    proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
    lines = []
    for line in proc.stdout:
        lines.append(line)
        if line.startswith("quadftc: serving on "):
            proc.drain = threading.Thread(target=proc.stdout.read, daemon=True)  # keep the pipe from filling
            proc.drain.start()
            return proc, line.split()[-1]
    proc.wait(10)
    raise RuntimeError("quadftc serve ended without reporting its address:\n" + "".join(lines))


def end_process(proc: subprocess.Popen, sig: int = signal.SIGTERM, timeout: float = 60) -> int:
    proc.send_signal(sig)
    code = proc.wait(timeout)
    drain = getattr(proc, "drain", None)
    if drain is not None:
        drain.join(timeout)
    proc.stdout.close()
    return code


def plant_node(fmu: Path, name: str, endpoint: str, credentials: Path, *extra: str) -> subprocess.Popen:
    """`quadftc plant` serving FMU as NAME on a service's bus at ENDPOINT, authenticated with the
    service's credentials file (extra: more flags, e.g. --tls-ca); its first stdout line says it serves."""
    cmd = [sys.executable, "-m", "quadftc.cli", "plant", "--fmu", str(fmu), "--name", name, "--connect", endpoint]
    return subprocess.Popen(
        [*cmd, "--credentials", str(credentials), *extra],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
