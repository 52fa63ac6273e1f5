"""What a run's metrics say about the flight, through the real service: the fault windows of the
events actually applied (a fault injected while the run flies included)."""

from __future__ import annotations

import numpy as np
import pytest
from tests.service.helpers import ended, short_spec, wait_for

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


def test_the_effectiveness_0_6_fault_ends_the_run_lost_early_with_its_reason(client):
    """The old default fault of both UIs: the spiral cannot hold it; the run ends where the error
    passes the 5 m bound, as `lost`, never `finished`, and says so in status, error, metrics and events."""
    fault = {"kind": "rotor_loe", "rotor": 1, "effectiveness": 0.6, "at_s": 5.0}
    r = client.post("/api/runs", json={"scenario": "paper-nominal", "mode": "lockstep", "faults": [fault]})
    assert r.status_code == 201, r.text
    run = wait_for(client, r.json()["id"], ended, timeout=120)
    assert run["status"] == "lost"
    m = run["metrics"]
    assert m["outcome"] == "lost"
    assert "passed the 5 m bound" in m["outcome_reason"] and run["error"] == m["outcome_reason"]
    assert run["k"] < run["n_steps"]  # ended early
    t, err = error_table(client, run["id"])
    assert len(t) == run["k"] and err[-1] > 5.0 and np.all(err[:-1] <= 5.0)  # the last row is the first past it
    assert m["sim_time_s"] == t[-1] and m["fault_time_s"] == 5.0
    events = client.get(f"/api/runs/{run['id']}/events").json()
    lost = [e for e in events if e["kind"] == "run_lost"]
    assert len(lost) == 1 and lost[0]["t"] == t[-1] and lost[0]["description"] == "vehicle " + m["outcome_reason"]
    # the inputs were pinned on their bounds on the way down: measured and in the event list
    assert m["thrust_on_bound_frac"] > 0.1
    assert any(e["kind"] == "saturation_start" and e["params"]["input"] == "thrust" for e in events)


def test_a_vehicle_under_the_ground_is_lost(client):
    """A hover at 1 m started spinning at 500 rad/s: it falls, and is lost once it is more than
    0.5 m under the reference's lowest point (the default ground), long before its 5 s are up."""
    spec = short_spec(5.0, initial={"p": [0.0, 0.0, 1.0], "v": [0.0, 0.0, 0.0], "omega": [500.0, 0.0, 0.0]})
    r = client.post("/api/runs", json={"spec": spec, "mode": "lockstep"})
    assert r.status_code == 201, r.text
    run = wait_for(client, r.json()["id"], ended, timeout=60)
    assert run["status"] == "lost" and run["metrics"]["outcome"] == "lost"
    assert "under the ground at 0.500 m" in run["metrics"]["outcome_reason"]
    rows = client.get(f"/api/runs/{run['id']}/telemetry", params={"limit": 5000}).json()["rows"]
    assert rows[-1]["p_z"] < 0.5 <= min(r["p_z"] for r in rows[:-1])


def test_a_custom_figure_eight_without_initial_starts_on_it_and_tracks(client):
    """No `initial`: the run starts at p_d(0) with the reference's velocity, level; it tracks to
    under 1 cm RMSE (the paper start, 21 m away, gave 16 m)."""
    spec = {
        "name": "eight",
        "duration_s": 20.0,
        "reference": {"kind": "figure-eight", "center": [0.0, 0.0, 2.0], "radius": 1.0, "period": 10.0},
    }
    r = client.post("/api/runs", json={"spec": spec, "mode": "lockstep"})
    assert r.status_code == 201, r.text
    assert r.json()["spec"]["initial"] is None
    run = wait_for(client, r.json()["id"], ended, timeout=120)
    assert run["status"] == "finished", run["error"]
    m = run["metrics"]
    assert m["rmse_m"] < 0.01 and m["mpc_fallbacks"] == 0
    assert m["outcome"] == "tracked"
    first = client.get(f"/api/runs/{run['id']}/telemetry", params={"limit": 1}).json()["rows"][0]
    for axis in "xyz":  # row 0 is the start: on the reference, with its velocity
        assert first[f"p_{axis}"] == pytest.approx(first[f"pd_{axis}"], abs=1e-12)
        assert first[f"v_{axis}"] == pytest.approx(first[f"vd_{axis}"], abs=1e-12)
    assert [first["q_x"], first["q_y"], first["q_z"]] == [0.0, 0.0, 0.0]


def test_the_loss_bounds_are_the_specs_own(client):
    """lost_when laid over a preset: with a 5 cm error bound the paper's fault (peak 10.7 cm) loses the
    vehicle soon after 15 s; an error bound that is not positive is a 422 with the field named."""
    body = {"scenario": "paper-fault", "mode": "lockstep", "lost_when": {"err_above_m": 0.05}}
    r = client.post("/api/runs", json=body)
    assert r.status_code == 201, r.text
    assert r.json()["spec"]["lost_when"] == {"err_above_m": 0.05, "z_below_m": None}
    run = wait_for(client, r.json()["id"], ended, timeout=120)
    assert run["status"] == "lost"
    assert "passed the 0.05 m bound" in run["metrics"]["outcome_reason"]
    assert 15.0 < run["metrics"]["sim_time_s"] < 20.0
    bad = client.post("/api/runs", json={**body, "lost_when": {"err_above_m": 0}})
    assert bad.status_code == 422 and "err_above_m" in bad.text
