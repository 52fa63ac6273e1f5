"""The `quadftc plant` command line that `quadftc serve` prints at start-up works as printed, also
for a tls/ endpoint (where a plant refuses to connect without the CA to check the service by)."""

from __future__ import annotations

import shlex
import subprocess
import sys
import time

import httpx
import pytest
from tests.service.helpers import REPO, end_process, serve_command

from quadftc.bus.session import free_tcp_port


def _start_up_lines(proc: subprocess.Popen) -> list[str]:
    """The service's start-up report, up to its `data` line."""
    lines = []
    for line in proc.stdout:
        lines.append(line.rstrip("\n"))
        if line.startswith("  data "):
            return lines
    raise AssertionError("quadftc serve ended before its start-up report:\n" + "\n".join(lines))


@pytest.mark.slow
def test_the_printed_plant_command_for_a_tls_endpoint_connects(tmp_path, quadrotor_fmu):
    data = tmp_path / "data"
    endpoint = f"tls/127.0.0.1:{free_tcp_port()}"
    cmd = serve_command(data, "--no-view", "--zenoh-listen", endpoint, "--zenoh-plant", "rig")
    service = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    node = None
    try:
        lines = _start_up_lines(service)
        url = next(line for line in lines if line.startswith("quadftc: serving on ")).split()[-1]
        hints = [line.split("quadftc plant ", 1)[1] for line in lines if "quadftc plant --connect" in line]
        ca = data / "bus" / "tls" / "ca.pem"
        assert len(hints) == 2 and all(f"--tls-ca {ca}" in hint for hint in hints), lines
        own = next(hint for hint in hints if "--name rig" in hint)
        node = subprocess.Popen(
            [sys.executable, "-m", "quadftc.cli", "plant", "--fmu", str(quadrotor_fmu), *shlex.split(own)],
            cwd=REPO,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        with httpx.Client(base_url=url, timeout=30) as client:
            deadline = time.monotonic() + 20  # a plant process start and a TLS handshake
            while "remote:rig" not in [p["id"] for p in client.get("/api/plants").json()]:
                assert node.poll() is None, node.stderr.read()
                assert time.monotonic() < deadline, "the plant started as printed never showed up"
                time.sleep(0.1)
    finally:
        if node is not None:
            node.terminate()
            node.wait(timeout=10)
        end_process(service)
