"""Campaigns over the service's HTTP API on a real socket: queued by POST /api/campaigns, followed
to their end by GET /api/campaigns/{id}, results and figures downloaded; a bad body is a 422 that
says why, a request without the token a 401."""

from __future__ import annotations

import io
import time

import httpx
import pytest
from tests.service.helpers import TOKEN, running_server

pytestmark = pytest.mark.slow

SMALL = {
    "name": "api-small",
    "scenario": "paper-nominal",
    "duration_s": 4.0,
    "fault": [{"kind": "rotor_loe", "rotor": [1, 2], "effectiveness": [0.9, 1.0], "at_s": 2.0}],
}
AUTH = {"Authorization": f"Bearer {TOKEN}"}


def wait_campaign(client: httpx.Client, campaign_id: str, timeout: float = 240.0) -> dict:
    deadline = time.monotonic() + timeout
    while True:
        got = client.get(f"/api/campaigns/{campaign_id}").json()
        if got["status"] not in ("queued", "running"):
            return got
        assert time.monotonic() < deadline, f"campaign never ended: {got}"
        time.sleep(0.2)


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    with running_server(tmp_path_factory.mktemp("data"), token=TOKEN, campaign_workers=2) as (url, _):
        with httpx.Client(base_url=url, timeout=30) as client:
            made = client.post("/api/campaigns", json=SMALL, headers=AUTH)
            assert made.status_code == 202, made.text
            assert made.json()["progress"]["total"] == 4
            yield client, wait_campaign(client, made.json()["id"])


def test_a_posted_campaign_flies_to_its_summary(finished):
    client, got = finished
    assert got["status"] == "finished", got
    assert got["progress"] == {"done": 4, "total": 4}
    summary = got["summary"]
    assert summary["flights"] == 4 and summary["failed"] == 0 and summary["engine"]["name"] == "dask"
    assert [c["id"] for c in client.get("/api/campaigns").json()] == [got["id"]]


def test_results_and_figures_download(finished):
    import pyarrow.parquet as pq

    client, got = finished
    res = client.get(got["results_url"])
    assert res.status_code == 200 and res.headers["content-type"] == "application/vnd.apache.parquet"
    rows = pq.read_table(io.BytesIO(res.content)).to_pylist()
    assert sorted((r["fault.rotor"], r["fault.effectiveness"]) for r in rows) == [
        (1, 0.9),
        (1, 1.0),
        (2, 0.9),
        (2, 1.0),
    ]
    assert all(r["status"] == "finished" and r["rmse_m"] > 0 for r in rows)
    assert [link.rsplit("/", 1)[-1] for link in got["figures"]] == [
        "outcomes.png",
        "map_fault.rotor__fault.effectiveness.png",
    ]
    for link in got["figures"]:
        png = client.get(link)
        assert png.status_code == 200 and png.content[:4] == b"\x89PNG"
    assert client.get(f"/api/campaigns/{got['id']}/figures/..%2Fsummary.json").status_code == 404


@pytest.mark.parametrize(
    ("body", "reason"),
    [
        ({**SMALL, "fault": [{"kind": "rotor_loe", "rotor": 7, "effectiveness": 0.9}]}, "less than or equal to 4"),
        ({**SMALL, "samples": 20_000}, "this service takes at most 10000"),
        ({**SMALL, "plant": {"fmu": "/etc/passwd"}}, "names its plant by id"),
        ({**SMALL, "plant": "no-such-plant"}, "unknown plant"),
        ({"name": "x"}, "either `scenario`"),
    ],
)
def test_a_bad_campaign_is_a_422_with_the_reason(finished, body, reason):
    client, _ = finished
    got = client.post("/api/campaigns", json=body, headers=AUTH)
    assert got.status_code == 422 and reason in got.json()["detail"], got.text
    assert "Traceback" not in got.text


def test_posting_needs_the_token_and_unknown_ids_are_404(finished):
    client, _ = finished
    assert client.post("/api/campaigns", json=SMALL).status_code == 401
    assert client.get("/api/campaigns/nope").status_code == 404
    assert client.get("/api/campaigns/nope/results").status_code == 404
