"""What a run's metrics say about the flight, through the real service: the fault windows of the
events actually applied (a fault injected while the run flies included)."""

from __future__ import annotations

import numpy as np
import pytest
from tests.service.helpers import ended, wait_for

from quadftc.sim.metrics import RECOVERY_BAND_M


def error_table(client, run_id: str) -> tuple[np.ndarray, np.ndarray]:
    rows = client.get(f"/api/runs/{run_id}/telemetry", params={"limit": 5000}).json()["rows"]
    return np.array([r["t"] for r in rows]), np.array([r["err"] for r in rows])


@pytest.mark.realtime
def test_a_live_fault_opens_the_fault_window_before_a_scheduled_one(client):
    """A +1 N rotor bias injected at about 5 s into the fault-free spiral, a scheduled 0.2 N bias at
    16 s: the first window opens at the live fault, closes at 16 s, and its recovery time is the
    one the telemetry shows (the error back inside the recovery band for good)."""
    scheduled = {"kind": "rotor_bias", "rotor": 4, "bias_n": 0.2, "at_s": 16.0}
    body = {"scenario": "paper-nominal", "mode": "realtime", "speed": 4.0, "duration_s": 17.0, "faults": [scheduled]}
    r = client.post("/api/runs", json=body)
    assert r.status_code == 201, r.text
    run_id = r.json()["id"]
    wait_for(client, run_id, lambda run: run["k"] >= 260)
    live = client.post(f"/api/runs/{run_id}/faults", json={"kind": "rotor_bias", "rotor": 1, "bias_n": 1.0})
    assert live.status_code == 201, live.text
    t_live = live.json()["t"]
    assert 5.0 <= t_live < 8.0  # injected at about 5.2 s; a loaded machine may lag a little

    run = wait_for(client, run_id, ended, timeout=120)
    assert run["status"] == "finished", run["error"]
    m = run["metrics"]
    assert m["fault_time_s"] == t_live
    first, second = m["faults"]
    assert (first["at_s"], first["kind"], first["until_s"]) == (t_live, "rotor_bias", 16.0)
    assert (second["at_s"], second["kind"]) == (16.0, "rotor_bias")

    t, err = error_table(client, run_id)
    window = (t >= t_live) & (t < 16.0)
    assert first["peak_err_m"] == pytest.approx(err[window].max(), rel=1e-12)  # the same float64 rows
    assert first["peak_err_m"] > RECOVERY_BAND_M  # the bias pushes the vehicle out of the band...
    outside = np.nonzero(window & (err > RECOVERY_BAND_M))[0]
    assert t[outside[-1] + 1] < 16.0  # ...and it is back inside it before the window closes
    assert first["recovery_time_s"] == pytest.approx(t[outside[-1] + 1] - t_live, abs=1e-9)
    assert first["mean_err_last_5s_m"] == pytest.approx(err[window & (t >= t[window][-1] - 5.0)].mean(), rel=1e-12)
    # the existing keys keep their meaning: from the first fault to the end of the run
    assert m["max_err_post_fault_m"] == pytest.approx(err[t >= t_live].max(), rel=1e-12)
    assert m["rmse_pre_fault_m"] == pytest.approx(np.sqrt(np.mean(err[t < t_live] ** 2)), rel=1e-9)
