"""Campaigns flown on Dask for real: an embedded local cluster of two worker processes, and a
scheduler and two workers started as separate processes that share no files with this one
(their own cache folder, no C compiler on their PATH): the FMU and the compiled solver reach
them through Dask, and their results are the local run's, value for value."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

import quadftc
from quadftc.campaign.results import LOG_NAME, read_table
from quadftc.campaign.run import run_campaign
from quadftc.campaign.spec import flights, parse
from quadftc.engine.inprocess import fly

pytestmark = pytest.mark.slow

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
            # lists travel as JSON text; numbers bit for bit (the same engine, the same spec)
            assert (json.loads(row[key]) if isinstance(value, list) else row[key]) == value, key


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


def _start(args: list[str], env: dict, log: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", *args], env=env, stdout=log.open("wb"), stderr=subprocess.STDOUT, cwd=log.parent
    )


def test_a_separate_scheduler_and_two_workers_give_the_local_results(local_run, tmp_path):
    out, summary = local_run
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    service_dir = str(Path(quadftc.__file__).resolve().parent.parent)
    env = {
        "PYTHONPATH": service_dir,
        "QUADFTC_CACHE": str(tmp_path / "worker-cache"),  # no FMU, no compiled solver in there
        "PATH": str(tmp_path / "no-bin"),  # and no C compiler to build them with
        "HOME": str(tmp_path),
    }
    scheduler = _start(
        ["distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
        env,
        tmp_path / "scheduler.log",
    )
    worker = _start(
        ["distributed.cli.dask_worker", address, "--nworkers", "2", "--nthreads", "1", "--no-dashboard"],
        env,
        tmp_path / "worker.log",
    )
    try:
        _wait_for_port(port, scheduler)
        remote = run_campaign(parse(CAMPAIGN), tmp_path / "remote", scheduler=address, workers=2, progress=False)
    finally:
        for proc in (worker, scheduler):
            proc.terminate()
        for proc in (worker, scheduler):
            try:
                proc.wait(30)
            except subprocess.TimeoutExpired:
                proc.kill()
    assert remote["engine"]["cluster"] == "scheduler" and remote["engine"]["workers"] == 2
    assert remote["engine"]["scheduler"] == address
    rows = read_table(tmp_path / "remote" / remote["results"])
    assert len({r["worker"] for r in rows}) >= 1
    assert _comparable(rows) == _comparable(read_table(out / summary["results"]))
    shipped = list((tmp_path / "worker-cache" / "mpc").glob("*.so"))
    assert shipped, "the compiled solver never reached the workers' cache"
    log = (tmp_path / "worker.log").read_text(errors="replace")
    assert "C compilation failed" not in log  # the workers found the shipped solver and compiled nothing


def _wait_for_port(port: int, proc: subprocess.Popen) -> None:
    deadline = time.monotonic() + START_TIMEOUT_S
    while time.monotonic() < deadline:
        assert proc.poll() is None, "the scheduler exited"
        try:
            socket.create_connection(("127.0.0.1", port), timeout=1.0).close()
            return
        except OSError:
            time.sleep(0.2)
    raise AssertionError("the scheduler did not listen in time")
