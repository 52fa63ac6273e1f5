"""The bus lets in only a run's participants: a foreign Zenoh session hears nothing and forges
nothing, a fake plant is not listed, an authenticated plant cannot forge faults or commands, a
taken port is an error, and a remote plant with credentials over TLS flies as before."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from contextlib import ExitStack
from dataclasses import replace
from pathlib import Path

import httpx
import numpy as np
import pytest
import zenoh
from tests.service.helpers import REPO, ended, plant_node, running_server, serve_command, short_spec, wait_for

from quadftc.bus import codec, keys
from quadftc.bus.directory import BusUnavailable, PlantDirectory, service_bus
from quadftc.bus.messages import FaultCommand, RotorCommand
from quadftc.bus.plant_node import PlantNode
from quadftc.bus.security import BusAuth, Credentials, issue_plant_credentials
from quadftc.bus.session import BusConfig, free_tcp_port, open_session, wait_matching
from quadftc.cli.plant import bus_config as plant_bus_config
from quadftc.engine import zenoh as zenoh_engine
from quadftc.engine.inprocess import fly
from quadftc.engine.zenoh import ZenohOptions, ZenohRun
from quadftc.plant.fmu_factory import FmuFactory
from quadftc.plant.interface import Faults, PlantState
from quadftc.sim.core import RunStatus
from quadftc.sim.scenario import ScenarioSpec

DEAD_ROTORS = Faults(effectiveness=np.zeros(4))  # the forged fault that once failed a run


def _own_listening_ports() -> set[int]:
    """TCP ports this process and its children listen on, read from /proc as `ss -ltnp` does."""
    pids, todo = set(), [os.getpid()]
    while todo:
        pid = todo.pop()
        pids.add(pid)
        for task in Path(f"/proc/{pid}/task").glob("*/children"):
            todo += [int(c) for c in task.read_text().split()]
    inodes = set()
    for pid in pids:
        for fd in Path(f"/proc/{pid}/fd").glob("*"):
            try:
                target = os.readlink(fd)
            except OSError:  # closed meanwhile
                continue
            if target.startswith("socket:["):
                inodes.add(target[8:-1])
    ports = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for line in Path(table).read_text().splitlines()[1:]:
            cols = line.split()
            if cols[3] == "0A" and cols[9] in inodes:  # 0A: LISTEN
                ports.add(int(cols[1].rsplit(":", 1)[1], 16))
    return ports


def _eavesdrop(session, heard: list[str]) -> list:
    """Subscribe to everything quadftc says, samples and liveliness tokens alike."""
    return [
        session.declare_subscriber(f"{keys.PREFIX}/**", lambda s: heard.append(str(s.key_expr))),
        session.liveliness().declare_subscriber(
            f"{keys.PREFIX}/**", lambda s: heard.append(str(s.key_expr)), history=True
        ),
    ]


def _forge(session, run_id: str, k: int) -> None:
    """A fault that kills every rotor, a command and a state of run `run_id`, as an attacker puts them."""
    session.put(keys.fault(run_id), codec.encode_fault(FaultCommand(at_k=k, faults=DEAD_ROTORS)))
    session.put(keys.cmd(run_id), codec.encode_command(RotorCommand(k=k, t=0.0, rotors=np.zeros(4))))


def test_a_foreign_session_hears_nothing_of_a_run_and_the_run_flies_on(quadrotor_fmu, monkeypatch):
    spec = ScenarioSpec.model_validate(short_spec(3.0))
    reference = fly(spec, fmu_path=quadrotor_fmu)
    run_ids: list[str] = []
    real = zenoh_engine.fly_embedded

    def seen(request, *args, **kwargs):  # the attacker would read the run id off the bus; the test is told it
        run_ids.append(request.run_id)
        return real(request, *args, **kwargs)

    monkeypatch.setattr(zenoh_engine, "fly_embedded", seen)
    before = _own_listening_ports()
    run = ZenohRun(spec, fmu_path=quadrotor_fmu)  # the service's default: the plant in its own process
    for _ in range(20):
        assert run.step() is not None
    endpoints = tuple(f"tcp/127.0.0.1:{p}" for p in sorted(_own_listening_ports() - before))
    assert endpoints, "the run listens somewhere: the controller's endpoint and the plant's"
    heard: list[str] = []
    wrong = BusAuth(credentials=Credentials("plant", "not-the-password"))
    # two listen in, two forge (a session hears its own puts: those are not the run's)
    configs = [BusConfig(connect=endpoints), BusConfig(connect=endpoints, auth=wrong)] * 2
    with ExitStack() as stack:
        sessions = [stack.enter_context(open_session(cfg)) for cfg in configs]
        subs = _eavesdrop(sessions[0], heard) + _eavesdrop(sessions[1], heard)
        for k in range(run.k, run.k + 40):
            for s in sessions[2:]:
                _forge(s, run_ids[0], k)
            assert run.step() is not None  # the run flies on while they try
        result = run.run()
        assert not any(list(s.info.peers_zid()) for s in sessions)  # no transport was accepted
        for sub in subs:
            sub.undeclare()
    assert heard == [], f"a foreign session heard the bus: {heard[:3]}"
    assert result.status is RunStatus.finished, result.error
    # bit for bit: the forged fault and commands never reached the plant
    assert result.metrics["rmse_m"] == reference.metrics["rmse_m"]
    assert result.metrics["max_err_m"] == reference.metrics["max_err_m"]


class _Plant:
    """A plant node on its own session (the built-in FMU) connected to `endpoint` with `auth`."""

    def __init__(self, endpoint: str, name: str, fmu: Path, auth: BusAuth | None):
        self.session = open_session(BusConfig(connect=(endpoint,), auth=auth))
        self.node = PlantNode(self.session, name, FmuFactory(fmu), close_after_run=False).start()

    def close(self) -> None:
        self.node.close()
        self.session.close()


def _listed(client: httpx.Client) -> list[str]:
    return [p["id"] for p in client.get("/api/plants").json()]


def _wait_listed(client: httpx.Client, plant_id: str, timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout  # liveliness reaches the service within moments
    while plant_id not in _listed(client):
        assert time.monotonic() < deadline, f"{plant_id} never showed up"
        time.sleep(0.05)


def _forge_plant(session, run_id: str, k: int) -> None:
    """_forge, and a plant state of run `run_id` at step k that puts the vehicle a metre off."""
    _forge(session, run_id, k)
    off = PlantState(k=k, t=0.0, p=np.ones(3), v=np.zeros(3), q=np.zeros(3), omega=np.zeros(3))
    session.put(keys.state(run_id), codec.encode_state(off))


def test_a_fake_plant_is_not_listed_and_no_other_holder_gets_into_a_plants_run(tmp_path, quadrotor_fmu):
    ep = f"tcp/127.0.0.1:{free_tcp_port()}"
    data = tmp_path / "data"
    spec = short_spec(3.0)
    reference = fly(ScenarioSpec.model_validate(spec), fmu_path=quadrotor_fmu)
    plants = ["real", "other"]
    with (
        running_server(data, zenoh_listen=[ep], zenoh_plants=plants) as (url, _),
        httpx.Client(base_url=url, timeout=60) as client,
    ):
        bus = data / "bus"
        shared = BusAuth.from_file(bus / "credentials")
        own = {n: BusAuth.from_file(bus / "plants" / n) for n in plants}
        assert {p.stat().st_mode & 0o777 for p in [bus / "credentials", *(bus / "plants").iterdir()]} == {0o600}
        with ExitStack() as stack:
            fake = stack.enter_context(open_session(BusConfig(connect=(ep,))))  # no credentials: "rig"
            # The shared file's holder and another plant's holder try to pass as plants they are not.
            # (the first two act, the last two only listen: a session hears its own puts)
            holders = [
                stack.enter_context(open_session(BusConfig(connect=(ep,), auth=a))) for a in (shared, own["other"]) * 2
            ]
            tokens = [
                s.liveliness().declare_token(keys.plant_token(n))
                for s, n in ((fake, "rig"), (holders[0], "other"), (holders[1], "impostor"))
            ]
            real = _Plant(ep, "real", quadrotor_fmu, own["real"])
            stack.callback(real.close)
            _wait_listed(client, "remote:real")
            assert [p for p in _listed(client) if p.startswith("remote:")] == ["remote:real"]
            refused = client.post("/api/runs", json={"spec": spec, "plant": "remote:rig"})
            assert refused.status_code == 422 and "rig" in refused.text
            # Both holders listen to everything and, told the run's id (they could guess it: it
            # starts with the plant's name), forge its state, a fault and commands while it flies.
            heard: list[str] = []
            subs = [sub for h in holders[2:] for sub in _eavesdrop(h, heard)]
            made = client.post("/api/runs", json={"spec": spec, "mode": "lockstep", "plant": "remote:real"})
            assert made.status_code == 201, made.text
            deadline = time.monotonic() + 30  # the plant takes the run within moments
            while real.node.current is None and not real.node.finished:
                assert time.monotonic() < deadline, "the plant never got the run"
                time.sleep(0.001)
            run_id = (real.node.current or real.node.finished[0]).request.run_id
            assert run_id.startswith("real@")
            forged = 0
            while real.node.current is not None:
                for h in holders[:2]:
                    _forge_plant(h, run_id, forged)
                forged += 1
                time.sleep(0.002)
            run = wait_for(client, made.json()["id"], ended)
            for x in subs + tokens:
                x.undeclare()
        assert forged > 0, "the holders did try while the run flew"
        assert heard == [], f"a holder heard the plant's run: {heard[:3]}"
        assert run["status"] == "finished", run
        assert run["metrics"]["rmse_m"] == reference.metrics["rmse_m"]  # nothing forged reached the run
        events = client.get(f"/api/runs/{run['id']}/events").json()
        assert not [e for e in events if e["kind"] == "foreign_fault"], events  # no fault reached the plant


def test_a_taken_zenoh_port_is_an_error_with_a_hint(tmp_path):
    with socket.socket() as squatter:
        squatter.bind(("127.0.0.1", 0))
        squatter.listen()
        ep = f"tcp/127.0.0.1:{squatter.getsockname()[1]}"
        cmd = serve_command(tmp_path / "data", "--no-view", "--zenoh-listen", ep)
        proc = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=60)
        assert proc.returncode == 2, proc.stdout + proc.stderr
        assert "port is taken" in proc.stderr and "--zenoh-listen" in proc.stderr
        assert "Traceback" not in proc.stderr and "serving on" not in proc.stdout
        # the same when the port goes between the check and the start: no quiet move elsewhere
        cfg, creds = service_bus([ep], [], tmp_path / "bus")
        with pytest.raises(BusUnavailable, match="port is taken"):
            PlantDirectory(cfg, creds).start()


def test_the_bus_does_not_listen_on_the_network_unencrypted(tmp_path):
    cmd = serve_command(tmp_path / "data", "--no-view", "--zenoh-listen", f"tcp/0.0.0.0:{free_tcp_port()}")
    proc = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "unencrypted" in proc.stderr and "tls/" in proc.stderr


@pytest.mark.slow
def test_a_remote_plant_with_credentials_flies_over_tls(tmp_path, quadrotor_fmu):
    ep = f"tls/127.0.0.1:{free_tcp_port()}"
    data = tmp_path / "data"
    spec = short_spec(3.0)
    with running_server(data, zenoh_listen=[ep]) as (url, _), httpx.Client(base_url=url, timeout=60) as client:
        bus = data / "bus"
        node = plant_node(quadrotor_fmu, "rig", ep, bus / "credentials", "--tls-ca", str(bus / "tls" / "ca.pem"))
        try:
            assert "quadftc plant" in node.stdout.readline()
            assert (bus / "tls" / "key.pem").stat().st_mode & 0o777 == 0o600
            _wait_listed(client, "remote:rig")
            made = client.post("/api/runs", json={"spec": spec, "mode": "lockstep", "plant": "remote:rig"})
            assert made.status_code == 201, made.text
            run = wait_for(client, made.json()["id"], ended)
            assert run["status"] == "finished", run
            expected = fly(ScenarioSpec.model_validate(spec), fmu_path=quadrotor_fmu).metrics
            assert run["metrics"]["rmse_m"] == expected["rmse_m"]  # the same flight, bit for bit
        finally:
            node.send_signal(signal.SIGTERM)
            node.wait(timeout=10)


def test_a_listening_plant_takes_faults_from_the_services_user_alone_and_lists_them(tmp_path, quadrotor_fmu):
    # A plant that listens lets in every user of its credentials file, and its access control lets
    # only the first (the service's) put commands and faults: another plant's user gets nothing
    # through. A holder of the service's own pair can still put a fault; the run cannot refuse
    # that one, but it is told (the plant reports every fault it applies) and lists it.
    ep = f"tcp/127.0.0.1:{free_tcp_port()}"
    issue_plant_credentials(tmp_path / "credentials", "other")
    creds, other = BusAuth.from_file(tmp_path / "credentials"), BusAuth.from_file(tmp_path / "plants" / "other")
    fault = {
        e: codec.encode_fault(FaultCommand(at_k=0, faults=Faults(effectiveness=np.array([e, 1.0, 1.0, 1.0]))))
        for e in (0.8, 0.5)
    }
    with open_session(plant_bus_config((ep,), (), creds, None, "rig")) as plant_side:
        node = PlantNode(plant_side, "rig", FmuFactory(quadrotor_fmu), close_after_run=False).start()
        try:
            spec = ScenarioSpec.model_validate(short_spec(3.0))
            run = ZenohRun(spec, options=ZenohOptions(connect=(ep,), plant="rig", auth=creds))
            with ExitStack() as stack:
                holder, rogue, listener = (
                    stack.enter_context(open_session(BusConfig(connect=(ep,), auth=a))) for a in (creds, other, other)
                )
                heard: list[str] = []
                subs = _eavesdrop(listener, heard)
                learnt: list[str] = []
                subs.append(
                    holder.declare_subscriber(f"{keys.PREFIX}/*/plant/state", lambda s: learnt.append(str(s.key_expr)))
                )
                while not learnt:
                    assert run.step() is not None
                run_id = learnt[0].split("/")[2]
                holder.put(keys.fault(run_id), fault[0.8])
                for k in range(run.k, run.k + 20):  # another plant's user tries, and hears nothing
                    _forge_plant(rogue, run_id, k)
                    rogue.put(keys.fault(run_id), fault[0.5])
                    rogue.get(keys.plant_start("rig"))
                    assert run.step() is not None
                result = run.run()
                for sub in subs:
                    sub.undeclare()
        finally:
            node.close()
    assert heard == [], f"another plant's user heard the plant: {heard[:3]}"
    foreign = [e for e in result.events if e["kind"] == "foreign_fault"]
    assert len(foreign) == 1, result.events  # the holder's; never the other user's
    assert foreign[0]["source"] == "bus"
    assert foreign[0]["params"]["faults"]["effectiveness"] == [0.8, 1.0, 1.0, 1.0]
    assert result.status is RunStatus.finished, result.error
    assert node.rejects.total == 0  # the other user's (empty) run requests never reached it


def test_quadftc_credentials_makes_private_files_once_and_a_certificate_for_every_host(tmp_path):
    def make(*hosts: str, plant: str | None = None) -> subprocess.CompletedProcess:
        args = [a for h in hosts for a in ("--host", h)] + (["--plant", plant] if plant else [])
        cmd = [sys.executable, "-m", "quadftc.cli", "credentials", str(tmp_path / "keys"), *args]
        return subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=60)

    first = make("rig.example")
    assert first.returncode == 0, first.stderr
    keys_dir = tmp_path / "keys"
    modes = {p.name: p.stat().st_mode & 0o777 for p in keys_dir.iterdir()}
    assert modes == {"credentials": 0o600, "key.pem": 0o600, "cert.pem": 0o644, "ca.pem": 0o644}
    assert keys_dir.stat().st_mode & 0o777 == 0o700
    secret = (keys_dir / "credentials").read_text()
    assert secret not in first.stdout and Credentials.read(keys_dir / "credentials").user == "plant"
    cert = (keys_dir / "cert.pem").read_bytes()
    assert make("rig.example").returncode == 0 and (keys_dir / "cert.pem").read_bytes() == cert  # kept
    assert make("10.0.0.7").returncode == 0 and (keys_dir / "cert.pem").read_bytes() != cert  # a new name
    assert (keys_dir / "credentials").read_text() == secret  # the password stays
    assert make("rig.example", plant="rig").returncode == 0
    users = [c.user for c in Credentials.read_all(keys_dir / "credentials")]
    assert users == ["plant", "rig"] and (keys_dir / "credentials").read_text().startswith(secret)
    rig = Credentials.read_all(keys_dir / "plants" / "rig")
    assert [c.user for c in rig] == ["rig"] and (keys_dir / "plants" / "rig").stat().st_mode & 0o777 == 0o600


def test_a_router_with_credentials_routes_only_for_sessions_that_present_them(tmp_path):
    ep = f"tcp/127.0.0.1:{free_tcp_port()}"
    creds_file = Credentials.generate("plant").write(tmp_path / "credentials")
    creds = BusAuth.from_file(creds_file)
    cmd = [sys.executable, "-m", "quadftc.cli", "router", "--listen", ep, "--credentials", str(creds_file)]
    router = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert "quadftc router" in router.stdout.readline()
        client = BusConfig(mode="client", connect=(ep,))
        with pytest.raises(zenoh.ZError, match="Unable to connect"):  # a client must reach the router: refused
            open_session(client)
        with (
            open_session(replace(client, auth=creds)) as sender,
            open_session(replace(client, auth=creds)) as member,
            open_session(BusConfig(connect=(ep,))) as outsider,  # a peer opens, but gets no transport
        ):
            got: dict[str, list[bytes]] = {"member": [], "outsider": []}
            subs = [
                s.declare_subscriber(
                    f"{keys.PREFIX}/r/status", lambda x, who=who: got[who].append(x.payload.to_bytes())
                )
                for who, s in (("member", member), ("outsider", outsider))
            ]
            publisher = sender.declare_publisher(f"{keys.PREFIX}/r/status")
            assert wait_matching(publisher, 10.0)
            publisher.put(b"routed")
            deadline = time.monotonic() + 10
            while not got["member"] and time.monotonic() < deadline:
                time.sleep(0.01)
            outsider.put(f"{keys.PREFIX}/r/status", b"from outside")
            time.sleep(0.2)  # what the outsider sent would be routed by now
            for sub in subs:
                sub.undeclare()
        assert got["member"] == [b"routed"]  # not the outsider's
        assert got["outsider"] == [b"from outside"]  # its own put, delivered in its own session only
    finally:
        router.send_signal(signal.SIGTERM)
        router.wait(timeout=10)


def test_a_plant_listening_beyond_loopback_needs_credentials_and_tls(tmp_path):
    def plant(*args: str) -> subprocess.CompletedProcess:
        cmd = [sys.executable, "-m", "quadftc.cli", "plant", *args]
        return subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=60)

    ep = f"tls/0.0.0.0:{free_tcp_port()}"
    bare = plant("--listen", ep)
    assert bare.returncode == 2 and "needs --credentials" in bare.stderr
    creds = Credentials.generate("plant").write(tmp_path / "credentials")
    no_cert = plant("--listen", ep, "--credentials", str(creds))
    assert no_cert.returncode == 2 and "--tls-certificate and --tls-key" in no_cert.stderr
    no_ca = plant("--connect", "tls/192.0.2.1:7447", "--credentials", str(creds))
    assert no_ca.returncode == 2 and "--tls-ca" in no_ca.stderr
    rig = issue_plant_credentials(tmp_path / "service" / "credentials", "rig")  # rig's own pair
    other_name = plant("--name", "real", "--connect", f"tcp/127.0.0.1:{free_tcp_port()}", "--credentials", str(rig))
    assert other_name.returncode == 2 and "use --name rig" in other_name.stderr


def test_a_plant_without_credentials_is_told_why_it_is_not_let_in(tmp_path):
    ep = f"tcp/127.0.0.1:{free_tcp_port()}"
    with running_server(tmp_path / "data", zenoh_listen=[ep]) as (url, _), httpx.Client(base_url=url) as client:
        cmd = [sys.executable, "-m", "quadftc.cli", "plant", "--name", "rig", "--connect", ep]
        node = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            assert "quadftc plant" in node.stdout.readline()
            warning = node.stderr.readline()  # after the plant's grace period, while Zenoh keeps trying
            assert "not connected to" in warning and "--credentials" in warning
            assert "remote:rig" not in _listed(client)
        finally:
            node.send_signal(signal.SIGTERM)
            node.wait(timeout=10)


def test_serve_gives_plants_users_of_their_own_from_the_command_line_or_the_environment(monkeypatch, tmp_path):
    import argparse

    from quadftc.cli import serve

    monkeypatch.setenv("QUADFTC_CONFIG", str(tmp_path / "absent.toml"))
    parser = argparse.ArgumentParser()
    serve.configure(parser)
    given = serve.settings(parser.parse_args(["--zenoh-plant", "rig", "--zenoh-plant", "real"]))
    assert given.zenoh_plants == ["rig", "real"]
    monkeypatch.setenv("QUADFTC_ZENOH_PLANTS", '["arm"]')
    assert serve.settings(parser.parse_args([])).zenoh_plants == ["arm"]
    with pytest.raises(BusUnavailable, match="plant name"):  # refused before a session opens
        service_bus([], [], tmp_path / "bus", plants=["bad@name"])
