"""The MPC's bounds are run-time parameters of its one compiled solver: runs requested over REST
with bounds the service has not flown before build and compile nothing."""

from __future__ import annotations

from tests.service.helpers import ended, wait_for

from quadftc.codegen import SOLVERS
from quadftc.resources import cache_dir


def _fly(client, T_bar: float | None) -> dict:
    body = {"scenario": "paper-nominal", "duration_s": 0.5}
    if T_bar is not None:
        body["controller"] = {"T_bar": T_bar}
    r = client.post("/api/runs", json=body)
    assert r.status_code == 201, r.text
    run = wait_for(client, r.json()["id"], ended)
    assert run["status"] == "finished", run["error"]
    return run


def test_a_new_thrust_bound_over_rest_compiles_nothing(client):
    _fly(client, None)  # the process's first run builds (and, if not cached, compiles) the solver
    builds, libraries = SOLVERS.builds, sorted((cache_dir() / "mpc").glob("*.so"))
    assert builds >= 1
    for T_bar in (6.0, 3.25, 1.5):
        run = _fly(client, T_bar)
        assert run["spec"]["controller"]["T_bar"] == T_bar
    # The engine's loops run in this process (the plant is the only other process), so the
    # builds counted here are the runs' own.
    assert SOLVERS.builds == builds
    assert sorted((cache_dir() / "mpc").glob("*.so")) == libraries
