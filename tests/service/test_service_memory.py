"""A long run's memory stays bounded: the engine's telemetry is the only full table of a run's rows
in the service (live reads come from it, the store keeps the history, the 3D view a decimated
buffer) and the co-simulation keeps no per-step record of its own beside it."""

from __future__ import annotations

import tempfile
from pathlib import Path

import httpx
import pytest
from tests.service.helpers import end_process, ended, start_cli_server, wait_for

from quadftc.sim.telemetry import COLUMNS

MIB = 1024 * 1024
# long enough that the bug this guards against (eight tables' worth, 59 MiB) is 1.7 times the bound below
DURATION_S = 300.0
TABLE_MIB = DURATION_S / 0.02 * len(COLUMNS) * 8 / MIB  # one full table of the run's rows


def _kib(pid: int, field: str) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith(field + ":"):
            return int(line.split()[1])
    raise KeyError(field)


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="reads the process's memory from /proc")
def test_a_long_lockstep_run_holds_about_one_table_of_rows():
    proc, url = start_cli_server(Path(tempfile.mkdtemp(prefix="quadftc-memory-")))
    try:
        with httpx.Client(base_url=url, timeout=60) as c:
            warm = c.post("/api/runs", json={"scenario": "paper-nominal", "duration_s": 2.0}).json()["id"]
            wait_for(c, warm, ended)  # the engine, controller and bus modules are loaded: not the run's rows
            before = _kib(proc.pid, "VmRSS")
            body = {"scenario": "paper-nominal", "duration_s": DURATION_S, "mode": "lockstep"}
            run_id = c.post("/api/runs", json=body).json()["id"]
            run = wait_for(c, run_id, ended, timeout=900)
            peak = _kib(proc.pid, "VmHWM")
    finally:
        end_process(proc)
    assert run["status"] == "finished", run["error"]
    growth_mib = (peak - before) / 1024
    # three tables (engine, run manager, view) and the bus's per-step records took over 8 tables' worth
    assert growth_mib < 2.5 * TABLE_MIB + 16, f"peak RSS grew {growth_mib:.0f} MiB for a {TABLE_MIB:.0f} MiB table"
