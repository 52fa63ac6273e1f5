"""The real controller and the real FMU as separate Zenoh participants: the plant node in
its own process reproduces the in-process driver exactly; a killed plant fails the run quickly
with its telemetry kept; the plant may live in another network namespace."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
import uuid

import numpy as np
import pytest

from quadftc.bus.security import BusAuth, Credentials, TlsFiles, self_signed
from quadftc.bus.session import free_tcp_port
from quadftc.engine.inprocess import fly
from quadftc.engine.zenoh import ZenohOptions, ZenohRun, fly_zenoh
from quadftc.sim.core import RunStatus
from quadftc.sim.presets import preset
from quadftc.sim.scenario import ScenarioSpec
from quadftc.sim.telemetry import INDEX

# the wall time of each MPC solve is measured, never used for control: the only column that differs
SOLVE_MS = INDEX["mpc_solve_ms"]


def _same_flight(a, b) -> bool:
    keep = [i for i in range(a.shape[1]) if i != SOLVE_MS]
    return a.shape == b.shape and np.array_equal(a[:, keep], b[:, keep], equal_nan=True)


def _short_spec(duration: float = 16.0, faults: bool = True) -> ScenarioSpec:
    data = preset("paper-fault").model_dump()
    data["duration_s"] = duration  # 16 s covers the fault at 15 s
    if not faults:
        data["faults"] = []
    return ScenarioSpec.model_validate(data)


def _start_plant_node(fmu, name, endpoint, netns=None, extra=()):
    cmd = [sys.executable, "-m", "quadftc.cli", "plant", "--fmu", str(fmu), "--name", name, "--listen", endpoint]
    cmd += list(extra)
    if netns:
        cmd = ["ip", "netns", "exec", netns] + cmd
    proc = subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=os.path.dirname(os.path.dirname(os.path.dirname(__file__))),
    )
    line = proc.stdout.readline()  # the node prints its banner once it serves: wait on it, no sleep
    if "quadftc plant" not in line:
        proc.kill()
        raise AssertionError(f"plant node did not start: {line!r} {proc.stderr.read()}")
    return proc


@pytest.mark.parametrize("outer_participant", [False, True], ids=["outer-inline", "outer-participant"])
def test_plant_process_reproduces_the_in_process_telemetry_exactly(quadrotor_fmu, outer_participant):
    spec = _short_spec()
    reference = fly(spec, fmu_path=quadrotor_fmu)
    options = ZenohOptions(separate_process=True, outer_participant=outer_participant)
    over_zenoh = ZenohRun(spec, fmu_path=quadrotor_fmu, options=options).run()
    assert over_zenoh.status is RunStatus.finished, over_zenoh.error
    assert _same_flight(reference.telemetry.data, over_zenoh.telemetry.data)
    assert over_zenoh.metrics["max_err_post_fault_m"] == reference.metrics["max_err_post_fault_m"]


def test_remote_plant_node_over_tcp_and_a_fault_injected_while_flying(quadrotor_fmu):
    name, endpoint = f"p{uuid.uuid4().hex[:6]}", f"tcp/127.0.0.1:{free_tcp_port()}"
    node = _start_plant_node(quadrotor_fmu, name, endpoint)
    try:
        spec = _short_spec(4.0, faults=False)
        run = ZenohRun(spec, fmu_path=quadrotor_fmu, options=ZenohOptions(connect=(endpoint,), plant=name))
        for _ in range(50):
            run.step()
        event = run.add_fault(preset("paper-fault").faults[2].model_copy(update={"at_s": None}))
        result = run.run()
        assert result.status is RunStatus.finished, result.error
        k = event["k"]
        sigma_T = 1.0 / (result.telemetry.col("sigma_p_true") / 2.618)  # sigma_p = m / sigma_T
        # the fault acts over [k, k+1): healthy in row k, faulty from row k + 1 on (state at k + 1)
        assert sigma_T[k] == pytest.approx(1.0) and sigma_T[k + 1] == pytest.approx(0.9)
    finally:
        node.send_signal(signal.SIGTERM)
        node.wait(timeout=10)


def test_killing_the_plant_fails_the_run_within_a_second_with_telemetry_kept(quadrotor_fmu):
    name, endpoint = f"p{uuid.uuid4().hex[:6]}", f"tcp/127.0.0.1:{free_tcp_port()}"
    node = _start_plant_node(quadrotor_fmu, name, endpoint)
    try:
        run = ZenohRun(preset("paper-nominal"), options=ZenohOptions(connect=(endpoint,), plant=name))
        for _ in range(100):
            run.step()
        node.kill()
        killed = time.monotonic()
        while run.step() is not None:
            pass
        run.close()
        assert run.status is RunStatus.failed
        assert "plant" in run.error  # e.g. plant_lost
        assert run.outcome.detected_at - killed < 1.0  # a lost plant is reported within 1 s
        assert run.telemetry.n >= 100  # what flew is kept
        assert run.events[-1]["kind"] == "run_failed"
    finally:
        node.kill()
        node.wait(timeout=10)


def _netns_available() -> str | None:
    if shutil.which("ip") is None:
        return "iproute2 is not installed"
    probe = f"qftcprobe{os.getpid()}"
    made = subprocess.run(["ip", "netns", "add", probe], capture_output=True, text=True)
    if made.returncode != 0:
        return f"cannot create a network namespace here: {made.stderr.strip()}"
    subprocess.run(["ip", "netns", "del", probe], capture_output=True)
    return None


@pytest.fixture
def netns():
    """A network namespace joined to this one by a veth pair: 10.213.7.1 here, 10.213.7.2 there."""
    why = _netns_available()
    if why:
        pytest.skip(why)
    ns, host, peer = f"qftc{os.getpid()}", f"qh{os.getpid() % 100000}", f"qp{os.getpid() % 100000}"
    steps = [
        ["ip", "netns", "add", ns],
        ["ip", "link", "add", host, "type", "veth", "peer", "name", peer],
        ["ip", "link", "set", peer, "netns", ns],
        ["ip", "addr", "add", "10.213.7.1/30", "dev", host],
        ["ip", "link", "set", host, "up"],
        ["ip", "netns", "exec", ns, "ip", "addr", "add", "10.213.7.2/30", "dev", peer],
        ["ip", "netns", "exec", ns, "ip", "link", "set", peer, "up"],
        ["ip", "netns", "exec", ns, "ip", "link", "set", "lo", "up"],
    ]
    try:
        for cmd in steps:
            subprocess.run(cmd, check=True, capture_output=True)
        yield ns
    finally:
        subprocess.run(["ip", "link", "del", host], capture_output=True)
        subprocess.run(["ip", "netns", "del", ns], capture_output=True)


def test_plant_in_another_network_namespace_reproduces_the_flight(quadrotor_fmu, netns, tmp_path):
    # Across hosts the bus runs over TLS with a credentials file: a plain tcp/ listener there is refused.
    name, endpoint = "nsplant", "tls/10.213.7.2:7447"
    tls = self_signed(tmp_path / "tls", ["10.213.7.2"])
    creds = Credentials.generate("plant").write(tmp_path / "credentials")
    extra = ["--credentials", str(creds), "--tls-certificate", str(tls.certificate), "--tls-key", str(tls.key)]
    refused = subprocess.run(
        [sys.executable, "-m", "quadftc.cli", "plant", "--listen", "tcp/10.213.7.2:7447", "--credentials", str(creds)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert refused.returncode == 2 and "unencrypted" in refused.stderr
    node = _start_plant_node(quadrotor_fmu, name, endpoint, netns=netns, extra=extra)
    try:
        spec = _short_spec(6.0, faults=False)
        remote = fly_zenoh(
            spec,
            fmu_path=quadrotor_fmu,
            connect=[endpoint],
            plant=name,
            auth=BusAuth.from_file(creds),
            tls=TlsFiles(ca=tls.ca),
        )
        assert remote.status is RunStatus.finished, remote.error
        assert _same_flight(fly(spec, fmu_path=quadrotor_fmu).telemetry.data, remote.telemetry.data)
    finally:
        node.send_signal(signal.SIGTERM)
        node.wait(timeout=10)


def test_a_run_the_bus_refuses_ends_failed_instead_of_hanging():
    spec = ScenarioSpec.model_validate({**_short_spec(1.0, faults=False).model_dump(), "duration_s": 0.005})
    run = ZenohRun(spec)  # 0.005 s is no whole step: the run request itself is refused
    assert run.step() is None  # returns at once (it used to block forever on a dead thread)
    assert run.status is RunStatus.failed and "n_steps" in run.error
