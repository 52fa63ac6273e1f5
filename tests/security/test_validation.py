"""No request puts a value in the service that it cannot fly or give back: no NaN or infinity anywhere
in a spec or a fault, bounds on what the controller and the pacing divide by, and a stored record that
no longer validates is listed with its reason instead of breaking every listing."""

from __future__ import annotations

import json
import time

import httpx
import pytest
from tests.service.helpers import running_server, short_spec

from quadftc.sim.telemetry import COLUMNS
from quadftc.store import Store

HEADERS = {"Content-Type": "application/json"}


def _post(url: str, path: str, text: str) -> httpx.Response:
    """A raw JSON text: Python's json writes Infinity and NaN, as a careless or hostile client would."""
    return httpx.post(f"{url}{path}", content=text, headers=HEADERS, timeout=60)


@pytest.mark.parametrize(
    "changes",
    [
        {"reference": {"kind": "step", "step_time": float("inf")}},
        {"reference": {"kind": "hover", "center": [0.0, float("nan"), 1.0]}},
        {"initial": {"p": [0.0, 0.0, float("-inf")]}},
        {"faults": [{"kind": "gust", "peak_n": [float("inf"), 0.0, 0.0], "at_s": 0.5}]},
        {"faults": [{"kind": "wrench", "sigma_T0": float("nan"), "at_s": 0.5}]},
        {"faults": [{"kind": "rotor_bias", "rotor": 1, "bias_n": 1.0, "at_s": float("inf")}]},
        {"controller": {"T_bar": float("inf")}},
    ],
)
def test_a_non_finite_value_in_a_spec_is_a_422_and_every_listing_still_answers(open_service, changes):
    r = _post(open_service, "/api/runs", json.dumps({"spec": short_spec(1.0, **changes)}))
    assert r.status_code == 422, r.text
    assert "finite" in r.text
    assert httpx.get(f"{open_service}/api/runs").status_code == 200


def test_non_finite_top_level_fields_are_422(open_service):
    for body in (
        {"scenario": "paper-fault", "duration_s": float("inf")},
        {"scenario": "paper-fault", "speed": float("nan")},
    ):
        r = _post(open_service, "/api/runs", json.dumps(body))
        assert r.status_code == 422, (body, r.text)


@pytest.mark.parametrize(
    "body",
    [
        {"scenario": "paper-fault", "mode": "realtime", "speed": 1e-300},
        {"spec": short_spec(1.0, faults=[{"kind": "wrench", "sigma_T": 0.0, "at_s": 0.5}])},
        {"spec": short_spec(1.0, faults=[{"kind": "rotor_loe", "rotor": 2, "effectiveness": 0.0, "at_s": 0.5}])},
        {"spec": short_spec(1.0, reference={"kind": "circle", "period": 1e-300})},
        {"spec": short_spec(1.0, reference={"kind": "circle", "radius": 1e300})},
        # a path at the float limit: its legs' lengths overflowed to an infinite duration
        {"spec": short_spec(1.0, reference={"kind": "waypoints", "waypoints": [[1e300, 0, 0], [-1e300, 0, 0]]})},
        {"spec": short_spec(1.0, reference={"kind": "waypoints", "waypoints": [[0, 0, 1], [1, 0, 1]], "speed": 1e-9})},
        {"spec": short_spec(1.0, reference={"kind": "hover", "center": [0.0, 0.0, 1e300]})},
        {"spec": short_spec(1.0, initial={"p": [1e300, 0.0, 1.0]})},
    ],
)
def test_a_value_the_flight_would_divide_by_zero_or_overflow_on_is_a_422(open_service, body):
    r = httpx.post(f"{open_service}/api/runs", json=body, timeout=60)
    assert r.status_code == 422, r.text


def test_an_injected_non_finite_or_zero_fault_is_a_422(open_service):
    run = httpx.post(f"{open_service}/api/runs", json={"spec": short_spec(30.0), "mode": "realtime"}, timeout=60)
    assert run.status_code == 201, run.text
    run_id = run.json()["id"]
    try:
        for fault in (
            '{"kind": "rotor_bias", "rotor": 1, "bias_n": NaN}',
            '{"kind": "wrench", "sigma_tau": [1.0, Infinity, 1.0]}',
            '{"kind": "wrench", "sigma_T": 0.0}',
        ):
            r = _post(open_service, f"/api/runs/{run_id}/faults", fault)
            assert r.status_code == 422, (fault, r.text)
        assert httpx.get(f"{open_service}/api/runs/{run_id}").json()["status"] in ("created", "running")
    finally:
        httpx.post(f"{open_service}/api/runs/{run_id}/stop", timeout=60)


def _record(run_id: str, spec: dict, created_at: float) -> dict:
    return {
        "id": run_id,
        "name": spec.get("name", "custom"),
        "status": "finished",
        "mode": "lockstep",
        "speed": 1.0,
        "plant_id": "builtin",
        "spec": spec,
        "request": {"spec": spec},
        "columns": list(COLUMNS),
        "dt": 0.001,
        "n_steps": 1000,
        "k": 1000,
        "created_at": created_at,
        "started_at": created_at,
        "ended_at": created_at + 1.0,
        "metrics": {},
    }


def test_a_stored_record_that_no_longer_validates_is_listed_with_its_reason(tmp_path):
    # What an infinite step time became in the database before the finite check: the store writes
    # a non-finite number as null, and a null step time is no spec.
    broken = short_spec(1.0, reference={"kind": "step", "step_time": None})
    good = short_spec(1.0)
    store = Store(tmp_path / "quadftc.sqlite3")
    store.open()
    now = time.time()
    store.insert_run(_record("brokenrun001", broken, now)).result()
    store.insert_run(_record("goodrun00001", good, now + 1)).result()
    store.close()
    with running_server(tmp_path) as (url, _):
        listing = httpx.get(f"{url}/api/runs")
        assert listing.status_code == 200, listing.text
        runs = {r["id"]: r for r in listing.json()}
        assert runs["goodrun00001"]["spec"]["reference"]["kind"] == "hover"
        assert runs["goodrun00001"]["error"] is None
        bad = runs["brokenrun001"]
        assert bad["spec"] is None
        assert "no longer validates" in bad["error"] and "step_time" in bad["error"]
        assert bad["status"] == "finished"
        one = httpx.get(f"{url}/api/runs/brokenrun001")
        assert one.status_code == 200 and one.json()["error"] == bad["error"]
        assert httpx.delete(f"{url}/api/runs/brokenrun001").status_code == 204
