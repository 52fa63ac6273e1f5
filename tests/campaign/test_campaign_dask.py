"""Campaigns flown on Dask for real: an embedded local cluster of two worker processes, and a
scheduler and two workers started as separate processes that share no files with this one
(their own cache folder, no C compiler on their PATH): the FMU and the compiled solver reach
them through Dask, and their results are the local run's, value for value."""

from __future__ import annotations

import contextlib
import json
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from tests.bus import test_bus_cosim

import quadftc
from quadftc.campaign.results import LOG_NAME, read_table
from quadftc.campaign.run import run_campaign
from quadftc.campaign.spec import flights, parse
from quadftc.engine.inprocess import fly

pytestmark = pytest.mark.slow
netns = test_bus_cosim.netns  # the fixture: a network namespace joined to this one by a veth pair

# Four short flights: a 6 s spiral with a loss of effectiveness at 3 s on rotor 1 or 4, 10 % or none.
CAMPAIGN = {
    "name": "small",
    "scenario": "paper-nominal",
    "duration_s": 6.0,
    "fault": [{"kind": "rotor_loe", "rotor": [1, 4], "effectiveness": [0.9, 1.0], "at_s": 3.0}],
}
# Wall-clock measurements: they differ from one flight of the same spec to the next.
TIMING = {"wall_s", "worker", "mpc_solve_ms_median", "mpc_solve_ms_p99"}
START_TIMEOUT_S = 90.0  # fresh interpreters importing distributed on a loaded 2-core box


def _comparable(rows: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in TIMING} for r in sorted(rows, key=lambda r: r["flight"])]


@pytest.fixture(scope="module")
def local_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("local")
    summary = run_campaign(parse(CAMPAIGN), out, workers=2, progress=False)
    return out, summary


def test_a_local_campaign_writes_rows_summary_and_figures(local_run):
    out, summary = local_run
    assert summary["flights"] == summary["flown"] == 4 and summary["failed"] == 0
    assert summary["engine"]["name"] == "dask" and summary["engine"]["cluster"] == "local"
    assert summary["engine"]["workers"] == 2
    assert summary["flights_per_s"] > 0 and summary["wall_s"] > 0
    assert json.loads((out / "summary.json").read_text()) == summary
    rows = read_table(out / summary["results"])
    assert [r["flight"] for r in rows] == [0, 1, 2, 3]
    assert {(r["fault.rotor"], r["fault.effectiveness"]) for r in rows} == {(1, 0.9), (1, 1.0), (4, 0.9), (4, 1.0)}
    assert all(r["outcome"] in ("tracked", "recovered", "degraded", "lost") for r in rows)
    assert len({r["worker"] for r in rows}) >= 1 and all(r["worker"] for r in rows)
    for name in summary["figures"]:
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "map_fault.rotor__fault.effectiveness.png" in summary["figures"]


def test_each_row_holds_every_metrics_key_of_the_flight_flown_alone(local_run):
    out, summary = local_run
    rows = read_table(out / summary["results"])
    for f, row in zip(flights(parse(CAMPAIGN)), rows):
        alone = fly(f.spec).metrics
        assert set(alone) <= set(row)
        for key, value in alone.items():
            if key in TIMING:
                continue
            # lists and records (the vehicle) travel as JSON text; numbers bit for bit (the same
            # engine, the same spec)
            assert (json.loads(row[key]) if isinstance(value, (list, dict)) else row[key]) == value, key


def test_an_interrupted_campaign_flies_only_what_is_left(local_run, tmp_path):
    out, summary = local_run
    lines = (out / LOG_NAME).read_text().splitlines()
    (tmp_path / LOG_NAME).write_text("\n".join(lines[:3]) + "\n" + lines[3][:20])  # killed mid-line
    again = run_campaign(parse(CAMPAIGN), tmp_path, workers=1, progress=False)
    assert again["resumed"] == 3 and again["flown"] == 1 and again["flights"] == 4
    assert _comparable(read_table(tmp_path / again["results"])) == _comparable(read_table(out / summary["results"]))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _worker_env(tmp_path: Path) -> dict[str, str]:
    """What a worker on another host has: the package, but its own (empty) cache folder and no
    C compiler on its PATH, so the FMU and the solver can reach it only through Dask."""
    return {
        "PYTHONPATH": str(Path(quadftc.__file__).resolve().parent.parent),
        "QUADFTC_CACHE": str(tmp_path / "worker-cache"),
        "PATH": str(tmp_path / "no-bin"),
        "HOME": str(tmp_path),
    }


@contextlib.contextmanager
def _processes(commands: list[tuple[list[str], str]], env: dict, folder: Path):
    """Start `python -m ARGS` for each (args, log name), with its output in folder/log; end them."""
    procs = []
    try:
        for args, log in commands:
            prefix, args = (args[:4], args[4:]) if args[1:2] == ["netns"] else ([], args)
            out = (folder / log).open("wb")
            procs.append(
                subprocess.Popen(
                    [*prefix, sys.executable, "-m", *args], env=env, stdout=out, stderr=subprocess.STDOUT, cwd=folder
                )
            )
        yield procs
    finally:
        for proc in reversed(procs):
            proc.terminate()
        for proc in procs:
            try:
                proc.wait(30)
            except subprocess.TimeoutExpired:
                proc.kill()


def _scheduler(host: str, port: int) -> list[str]:
    return ["distributed.cli.dask_scheduler", "--host", host, "--port", str(port), "--no-dashboard"]


def _worker(address: str, host: str, n: int = 1) -> list[str]:
    args = ["distributed.cli.dask_worker", address, "--host", host, "--nworkers", str(n), "--nthreads", "1"]
    return [*args, "--no-dashboard"]


def _assert_shipped(tmp_path: Path, logs: list[str]) -> None:
    shipped = list((tmp_path / "worker-cache" / "mpc").glob("*.so"))
    assert shipped, "the compiled solver never reached the workers' cache"
    for log in logs:  # the workers found the shipped solver and compiled nothing
        assert "C compilation failed" not in (tmp_path / log).read_text(errors="replace")


def test_a_separate_scheduler_and_two_workers_give_the_local_results(local_run, tmp_path):
    out, summary = local_run
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    commands = [(_scheduler("127.0.0.1", port), "scheduler.log"), (_worker(address, "127.0.0.1", 2), "worker.log")]
    with _processes(commands, _worker_env(tmp_path), tmp_path) as (scheduler, _):
        _wait_for_port("127.0.0.1", port, scheduler)
        remote = run_campaign(parse(CAMPAIGN), tmp_path / "remote", scheduler=address, workers=2, progress=False)
    assert remote["engine"]["cluster"] == "scheduler" and remote["engine"]["workers"] == 2
    assert remote["engine"]["scheduler"] == address
    rows = read_table(tmp_path / "remote" / remote["results"])
    assert _comparable(rows) == _comparable(read_table(out / summary["results"]))
    _assert_shipped(tmp_path, ["worker.log"])


def test_a_worker_in_another_network_namespace_flies_its_share(local_run, netns, tmp_path):
    out, summary = local_run
    here, there, port = "10.213.7.1", "10.213.7.2", _free_port()
    address = f"tcp://{here}:{port}"
    commands = [
        (_scheduler(here, port), "scheduler.log"),
        (_worker(address, here), "worker-here.log"),
        ([str(shutil.which("ip")), "netns", "exec", netns, *_worker(address, there)], "worker-there.log"),
    ]
    with _processes(commands, _worker_env(tmp_path), tmp_path) as (scheduler, *_):
        _wait_for_port(here, port, scheduler)
        remote = run_campaign(parse(CAMPAIGN), tmp_path / "remote", scheduler=address, workers=2, progress=False)
    rows = read_table(tmp_path / "remote" / remote["results"])
    hosts = {r["worker"].split("//")[1].rsplit(":", 1)[0] for r in rows}
    assert hosts == {here, there}  # each worker took flights: one slot each, four flights
    assert _comparable(rows) == _comparable(read_table(out / summary["results"]))
    _assert_shipped(tmp_path, ["worker-here.log", "worker-there.log"])


def _wait_for_port(host: str, port: int, proc: subprocess.Popen) -> None:
    deadline = time.monotonic() + START_TIMEOUT_S
    while time.monotonic() < deadline:
        assert proc.poll() is None, "the scheduler exited"
        try:
            socket.create_connection((host, port), timeout=1.0).close()
            return
        except OSError:
            time.sleep(0.2)
    raise AssertionError("the scheduler did not listen in time")
