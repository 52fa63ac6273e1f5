"""Fuzzing the HTTP API on a real uvicorn socket with a token configured: schemathesis against the
service's own OpenAPI document (no 5xx, every answer as documented), and Hypothesis on the fault
schema (any JSON is a validated FaultSpec or a ValidationError; POST /faults never answers 5xx)."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import httpx
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pydantic import TypeAdapter, ValidationError
from tests.service.helpers import TOKEN, running_server, short_spec, wait_for

from quadftc.sim.scenario import FaultSpec

AUTH = {"Authorization": f"Bearer {TOKEN}"}


@pytest.fixture(scope="module")
def guarded(tmp_path_factory):
    """A service with a token; one run kept flying (a target for faults), one already finished."""
    data = tmp_path_factory.mktemp("fuzz-data")
    # max_live_runs=2: the fuzzer's own POST /api/runs may start a run or two (409 after that), so
    # the two shared cores are not taken over by what it starts.
    with running_server(data, token=TOKEN, max_live_runs=2) as (url, _):
        with httpx.Client(base_url=url, headers=AUTH, timeout=60) as c:
            done = c.post("/api/runs", json={"spec": short_spec(0.2)}).json()["id"]
            wait_for(c, done, lambda r: r["status"] == "finished")
            flying = c.post("/api/runs", json={"spec": short_spec(600.0), "mode": "realtime"}).json()["id"]
            wait_for(c, flying, lambda r: r["status"] == "running")
            yield url, flying
            c.post(f"/api/runs/{flying}/stop")


# -- the fault schema --------------------------------------------------------------------------------

scalars = (
    st.none() | st.booleans() | st.integers() | st.integers(-(10**30), 10**30) | st.floats() | st.text(max_size=12)
)
json_values = st.recursive(
    scalars,
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
    max_leaves=12,
)
KINDS = ["rotor_loe", "rotor_bias", "wrench", "gust", "mass_rate", "clear", "nope", ""]
FIELDS = [
    "at_s",
    "rotor",
    "effectiveness",
    "bias_n",
    "sigma_T",
    "sigma_tau",
    "sigma_T0",
    "sigma_tau0",
    "peak_n",
    "duration_s",
    "profile",
    "rate_kg_s",
    "extra",
]
fault_like = st.fixed_dictionaries({"kind": st.sampled_from(KINDS)}, optional={name: json_values for name in FIELDS})
any_body = fault_like | json_values

ADAPTER = TypeAdapter(FaultSpec)
FUZZ = settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture]
)


@FUZZ
@given(body=any_body)
def test_any_json_is_a_fault_or_a_validation_error(body):
    try:
        fault = ADAPTER.validate_python(body)
    except ValidationError:
        return
    dumped = fault.model_dump()
    assert all(math.isfinite(x) for x in _numbers(dumped))  # what validates is finite
    assert ADAPTER.validate_python(dumped) == fault  # and round-trips


def _numbers(obj):
    if isinstance(obj, dict):
        for v in obj.values():
            yield from _numbers(v)
    elif isinstance(obj, list):
        for v in obj:
            yield from _numbers(v)
    elif isinstance(obj, float):
        yield obj


@FUZZ
@given(body=any_body)
def test_post_faults_never_answers_a_server_error(guarded, body):
    url, flying = guarded
    # The JSON as a client could send it: Python's json writes NaN/Infinity tokens, which the
    # service must refuse like any other bad body (no allow_nan=False here, on purpose).
    content = json.dumps(body)
    r = httpx.post(
        f"{url}/api/runs/{flying}/faults",
        content=content,
        timeout=30,
        headers={**AUTH, "Content-Type": "application/json"},
    )
    assert r.status_code < 500, r.text
    assert r.status_code in (201, 409, 422), r.text
    try:
        ADAPTER.validate_json(content)
        valid = True
    except ValidationError:
        valid = False
    if not valid:
        assert r.status_code == 422, r.text  # refused as the schema refuses it
    assert "detail" in r.json() or r.status_code == 201


# -- last: it may stop or delete the runs it finds ------------------------------------------------


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_schemathesis_finds_no_server_error_and_no_schema_violation(guarded, tmp_path):
    url, _ = guarded
    # Two checks are left out. positive_data_acceptance: some constraints cannot be said in OpenAPI
    # (exactly one of `scenario` and `spec`, a preset's name, valid base64 of a real FMU, a JSON
    # page of at most 10 000 rows while CSV has no such bound), so schema-valid bodies may get a
    # 422. negative_data_rejection: pydantic's lax mode takes 0 for false and "1.5" for 1.5.
    # The coverage phase (~7 000 cases, too long for the suite) is run by hand.
    cmd = [
        sys.executable,
        "-m",
        "schemathesis.cli",
        "run",
        f"{url}/openapi.json",
        "--header",
        f"Authorization: Bearer {TOKEN}",
        "--checks",
        "all",
        "--exclude-checks",
        "positive_data_acceptance,negative_data_rejection",
        "--max-examples",
        "15",
        "--seed",
        "8",
        "--phases",
        "examples,fuzzing",
        "--request-timeout",
        "30",
        "--max-time",
        "45",
    ]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=tmp_path)
    tail = "\n".join(done.stdout.splitlines()[-80:])
    print(tail)
    assert done.returncode == 0, tail
    assert "Tested: " in done.stdout, tail  # it did test the operations of the spec
    r = httpx.get(f"{url}/api/health")
    assert r.json() == {"status": "ok"}  # and the service is still there
