"""Faults of the controller's solver: IPOPT solves from several runs at once (the service flies
each run's controller in a thread of its own) must not crash the process; a solver that fails
every solve leaves the run flying on the Lemma-1 fallback, counted in mpc_fallbacks."""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import replace

import httpx
from tests.service.helpers import REPO, ended, running_server, short_spec, wait_for

from quadftc.sim.binding import build_controller


def test_ipopt_runs_in_parallel_threads_neither_crash_nor_change_the_flight():
    # In a child: IPOPT (its MUMPS) is not thread-safe, so unserialised solves kill the process (SIGSEGV or abort).
    done = subprocess.run(
        [sys.executable, "-m", "tests.hardening._ipopt_threads", "3", "20"],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, f"exit {done.returncode}: {done.stderr[-2000:]}"
    out = json.loads(done.stdout.strip().splitlines()[-1])
    assert out["runs"] == 3 and out["steps"] == 1000
    assert out["differ"] == ["mpc_solve_ms"]  # the same flights, bit for bit; only wall-clock times differ


def failing_solver_engine(spec, plant):
    """The service's default engine (plant in its own process over Zenoh) whose every MPC solve
    fails (MPCConfig.force_fail), so that each outer step applies the Lemma-1 fallback."""
    from quadftc.engine.zenoh import ZenohOptions, ZenohRun

    run = ZenohRun(spec, fmu_path=plant.fmu_path, mapping=plant.mapping, options=ZenohOptions(separate_process=True))
    run.cfg = run.cfg.with_(mpc=replace(run.cfg.mpc, force_fail=True))
    run.controller = build_controller(run.cfg, run.reference)
    return run


def test_a_solver_that_always_fails_leaves_the_run_flying_on_the_fallback(tmp_path):
    with running_server(tmp_path, app_options={"engine_factory": failing_solver_engine}) as (url, _):
        with httpx.Client(base_url=url, timeout=60) as c:
            run_id = c.post("/api/runs", json={"spec": short_spec(2.0)}).json()["id"]
            run = wait_for(c, run_id, ended)
            mpc = c.get(f"/api/runs/{run_id}/mpc").json()
    assert run["status"] == "finished", run["error"]
    m = run["metrics"]
    assert m["mpc_solves"] == 20 and m["mpc_fallbacks"] == 20  # 2 s / 0.1 s outer steps, every one
    assert all(s["fallback"] and not s["success"] for s in mpc["solves"]) and len(mpc["solves"]) == 20
    # Lemma 1's point is feasible by construction: a hover started on the spot stays within 5 cm
    assert m["max_err_m"] < 0.05, m
