"""Requests that once broke the API (a 500, a hang, invalid JSON), each pinned by a direct test."""

from __future__ import annotations

import httpx
import pytest
from tests.service.helpers import ended, short_spec, wait_for


@pytest.fixture(scope="module")
def finished(service):
    with httpx.Client(base_url=service, timeout=60) as c:
        run_id = c.post("/api/runs", json={"spec": short_spec(0.2)}).json()["id"]
        wait_for(c, run_id, ended)
    return run_id


@pytest.mark.parametrize("path", ["events", "telemetry", "telemetry?format=csv"])
def test_a_step_index_past_sqlite_integers_is_a_422_not_a_500(client, finished, path):
    sep = "&" if "?" in path else "?"
    r = client.get(f"/api/runs/{finished}/{path}{sep}start={2**110}")
    assert r.status_code == 422, r.text
    r = client.get(f"/api/runs/{finished}/{path}{sep}start=1&limit={2**63}")
    assert r.status_code == 422, r.text
    assert client.get(f"/api/runs/{finished}/{path}{sep}start=2147483647").status_code == 200  # the bound itself


def test_a_405_names_every_method_of_the_path(client, finished):
    for method, path, allow in (
        ("PATCH", f"/api/runs/{finished}", "DELETE, GET, HEAD"),
        ("OPTIONS", "/api/runs", "GET, HEAD, POST"),
        ("OPTIONS", f"/api/runs/{finished}/stop", "POST"),
        ("PUT", "/api/plants/builtin", "DELETE, GET, HEAD"),
    ):
        r = client.request(method, path)
        assert r.status_code == 405 and r.headers["allow"] == allow, (method, path, r.headers.get("allow"))


def test_the_spec_documents_every_error_the_api_answers(client):
    doc = client.get("/openapi.json").json()
    for path, ops in doc["paths"].items():
        for method, op in ops.items():
            codes = set(op["responses"])
            if path.startswith("/api/runs") or path.startswith("/api/plants"):
                assert {"404", "422"} <= codes, (method, path, codes)
            if method in ("post", "delete"):
                assert "401" in codes, (method, path, codes)
            for code, response in op["responses"].items():
                if code.startswith("4"):  # errors are JSON {"detail": ...}, also on the event stream
                    assert list(response["content"]) == ["application/json"], (method, path, code)
    problem = doc["components"]["schemas"]["Problem"]["properties"]["detail"]
    assert {s["type"] for s in problem["anyOf"]} == {"string", "array"}  # a message, or validation errors


def test_a_fault_kind_is_required_in_the_spec_as_it_is_by_the_service(client, finished):
    schemas = client.get("/openapi.json").json()["components"]["schemas"]
    for name in ("RotorLoE", "RotorBias", "WrenchFault", "Gust", "MassRate", "ClearFaults"):
        assert schemas[name]["required"][0] == "kind", name
    r = client.post(f"/api/runs/{finished}/faults", json={"rotor": 1, "effectiveness": 0.5})
    assert r.status_code == 422


def test_a_controller_that_cannot_be_built_is_refused_at_creation(client):
    before = client.get("/api/runs").json()
    r = client.post("/api/runs", json={"spec": short_spec(1.0, controller={"T_bar": 5e-324})})
    assert r.status_code == 422, r.text
    assert "cannot be flown" in r.json()["detail"] and "non-empty input set" in r.json()["detail"]
    assert client.get("/api/runs").json() == before  # nothing created, no run failing in its worker


def test_a_run_shorter_than_one_step_is_refused_at_creation(client):
    # It used to be created, then hang in `running` at k = 0 (its engine's worker never ended):
    # a fault POSTed to it waited 30 s, a stop as long.
    r = client.post("/api/runs", json={"spec": short_spec(1e-5)})
    assert r.status_code == 422 and "shorter than one inner step" in r.json()["detail"], r.text
    assert client.post("/api/runs", json={"spec": short_spec(0.02)}).status_code == 201  # one step is fine


def test_a_body_that_is_not_utf8_is_a_documented_400(client):
    r = client.post("/api/runs", content=b"\xff\x07", headers={"Content-Type": "application/json"})
    assert r.status_code in (400, 422), r.text
    doc = client.get("/openapi.json").json()
    assert str(r.status_code) in doc["paths"]["/api/runs"]["post"]["responses"]
