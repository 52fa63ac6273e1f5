"""Every invalid body or parameter gets a 4xx with a reason, and nothing of it is applied."""

from __future__ import annotations

import httpx
import pytest
from tests.service.helpers import short_spec, wait_for
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect


def reason(response: httpx.Response) -> str:
    detail = response.json()["detail"]
    return detail if isinstance(detail, str) else " ".join(f"{e['loc']} {e['msg']}" for e in detail)


BAD_RUNS = [
    ({"scenario": "no-such-preset"}, "unknown scenario"),
    ({}, "exactly one of"),
    ({"scenario": "hover", "spec": short_spec()}, "exactly one of"),
    ({"scenario": "hover", "mode": "fast"}, "mode"),
    ({"scenario": "hover", "speed": 0}, "greater than or equal to 0.01"),
    ({"scenario": "hover", "speed": "inf"}, "speed"),
    ({"scenario": "hover", "duration_s": -1}, "duration_s"),
    ({"scenario": "hover", "plant": "no-such-plant"}, "unknown plant"),
    ({"scenario": "hover", "colour": "red"}, "colour"),
    ({"spec": short_spec(2.0, faults=[{"kind": "rotor_loe", "rotor": 7, "effectiveness": 0.5, "at_s": 1}])}, "rotor"),
    (
        {"spec": short_spec(2.0, faults=[{"kind": "rotor_loe", "rotor": 1, "effectiveness": 0.5, "at_s": 9}])},
        "after the run's end",
    ),
    (
        {
            "scenario": "hover",
            "duration_s": 1.0,
            "faults": [{"kind": "gust", "peak_n": [1, 0, 0], "duration_s": 0, "at_s": 0.5}],
        },
        "duration_s",
    ),
    ({"spec": {**short_spec(), "initial": {"p": [0, 0]}}, "mode": "lockstep"}, "initial"),
]


@pytest.mark.parametrize(("body", "why"), BAD_RUNS)
def test_bad_run_bodies_are_refused_and_create_nothing(client, body, why):
    before = len(client.get("/api/runs").json())
    r = client.post("/api/runs", json=body)
    assert r.status_code == 422, r.text
    assert why in reason(r)
    assert len(client.get("/api/runs").json()) == before


def test_nan_malformed_and_oversized_bodies(client):
    nan = client.post(
        "/api/runs", content='{"scenario": "hover", "speed": NaN}', headers={"content-type": "application/json"}
    )
    assert nan.status_code == 422 and "finite" in reason(nan)
    broken = client.post("/api/runs", content='{"scenario": ', headers={"content-type": "application/json"})
    assert broken.status_code == 422 and "JSON" in reason(broken)
    huge = client.post("/api/runs", json={"scenario": "hover", "description": "x" * (2 * 1024 * 1024)})
    assert huge.status_code == 413


@pytest.mark.parametrize(
    "path",
    [
        "/api/runs/nope",
        "/api/runs/nope/telemetry",
        "/api/runs/nope/telemetry?format=csv",
        "/api/runs/nope/events",
        "/api/runs/nope/mpc",
        "/api/runs/nope/faults",
        "/api/runs/nope/sse",
        "/api/scenarios/nope",
        "/api/plants/nope",
    ],
)
def test_unknown_resources_are_404(client, path):
    r = client.get(path)
    assert r.status_code == 404 and "nope" in reason(r)


def test_unknown_run_for_changes_is_404(client):
    assert client.post("/api/runs/nope/stop").status_code == 404
    assert client.delete("/api/runs/nope").status_code == 404
    r = client.post("/api/runs/nope/faults", json={"kind": "rotor_loe", "rotor": 1, "effectiveness": 0.5})
    assert r.status_code == 404 and "nope" in reason(r)


def test_stream_of_an_unknown_run_is_refused(service):
    with pytest.raises(InvalidStatus):
        connect("ws" + service[len("http") :] + "/api/runs/nope/stream", open_timeout=10)


@pytest.fixture(scope="module")
def flying(service):
    """A real-time run that flies for the whole module, then is stopped."""
    with httpx.Client(base_url=service, timeout=60) as c:
        run_id = c.post("/api/runs", json={"spec": short_spec(120.0), "mode": "realtime"}).json()["id"]
        wait_for(c, run_id, lambda run: run["k"] >= 30)
        yield run_id
        c.post(f"/api/runs/{run_id}/stop")


BAD_FAULTS = [
    ({"kind": "rotor_loe", "rotor": 0, "effectiveness": 0.5}, "rotor"),
    ({"kind": "rotor_loe", "rotor": 5, "effectiveness": 0.5}, "rotor"),
    ({"kind": "rotor_loe", "rotor": "one", "effectiveness": 0.5}, "rotor"),
    ({"kind": "rotor_loe", "rotor": 1, "effectiveness": 1.5}, "effectiveness"),
    ({"kind": "rotor_loe", "rotor": 1, "effectiveness": -0.1}, "effectiveness"),
    ({"kind": "rotor_loe", "rotor": 1}, "effectiveness"),
    ({"kind": "rotor_loe", "rotor": 1, "effectiveness": 0.5, "at_s": -1}, "at_s"),
    ({"kind": "rotor_loe", "rotor": 1, "effectiveness": 0.5, "at_s": 0.0}, "in the past"),
    ({"kind": "rotor_loe", "rotor": 1, "effectiveness": 0.5, "at_s": 500.0}, "after the run's end"),
    ({"kind": "rotor_bias", "rotor": 2, "bias_n": 99}, "bias_n"),
    ({"kind": "wrench", "sigma_tau": [0.9, 0.9]}, "sigma_tau"),
    ({"kind": "wrench", "sigma_tau": [0.9, 1.2, 0.9]}, "sigma_tau"),
    ({"kind": "gust", "duration_s": 0}, "duration_s"),
    ({"kind": "gust", "profile": "sine"}, "profile"),
    ({"kind": "mass_rate", "rate_kg_s": 3}, "rate_kg_s"),
    ({"kind": "explode"}, "kind"),
    ({"rotor": 1, "effectiveness": 0.5}, "kind"),
]


@pytest.mark.parametrize(("body", "why"), BAD_FAULTS)
def test_bad_faults_are_refused_and_not_applied(client, flying, body, why):
    before = client.get(f"/api/runs/{flying}/events").json()
    r = client.post(f"/api/runs/{flying}/faults", json=body)
    assert r.status_code == 422, r.text
    assert why in reason(r)
    assert client.get(f"/api/runs/{flying}/events").json() == before


@pytest.mark.parametrize(
    "raw",
    [
        '{"kind": "rotor_loe", "rotor": 1, "effectiveness": NaN}',
        '{"kind": "rotor_loe", "rotor": 1, "effectiveness": 0.5, "at_s": NaN}',
        '{"kind": "gust", "peak_n": [Infinity, 0, 0]}',
    ],
)
def test_non_finite_faults_are_refused(client, flying, raw):
    r = client.post(f"/api/runs/{flying}/faults", content=raw, headers={"content-type": "application/json"})
    assert r.status_code == 422, r.text
    assert client.get(f"/api/runs/{flying}/events").json() == []


@pytest.mark.parametrize("params", [{"start": -1}, {"limit": 0}, {"limit": 20000}, {"format": "xml"}, {"start": "abc"}])
def test_bad_telemetry_parameters(client, flying, params):
    r = client.get(f"/api/runs/{flying}/telemetry", params=params)
    assert r.status_code == 422, r.text


def test_bad_stream_parameters(client, flying):
    assert client.get(f"/api/runs/{flying}/sse", params={"every": 0}).status_code == 422
    assert client.get(f"/api/runs/{flying}/events", params={"start": -3}).status_code == 422


def test_plant_upload_needs_a_token_configured(client):
    r = client.post("/api/plants", json={"name": "x", "fmu_base64": "AAAA"})
    assert r.status_code == 403 and "token" in reason(r)
    assert [p["id"] for p in client.get("/api/plants").json()] == ["builtin"]
    assert client.delete("/api/plants/builtin").status_code == 409
