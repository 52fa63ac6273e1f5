"""A web page on another site must not drive the service: not by calling the API from the page
(Origin), not by re-pointing its own name at 127.0.0.1 (DNS rebinding: Host), not through the
streams; and a client without the token learns no server path from /api/info."""

from __future__ import annotations

import asyncio
import json
from urllib.parse import urlsplit

import httpx
import pytest
import websockets
from tests.service.helpers import TOKEN, running_server, short_spec

EVIL = "http://evil.example"


def _run(url: str) -> str:
    r = httpx.post(f"{url}/api/runs", json={"spec": short_spec(1.0)}, timeout=60)
    assert r.status_code == 201, r.text
    return r.json()["id"]


def test_a_rebinding_host_is_refused_and_starts_nothing(open_service):
    port = urlsplit(open_service).port
    before = httpx.get(f"{open_service}/api/runs").json()
    for method, path in (("POST", "/api/runs"), ("GET", "/api/runs"), ("GET", "/api/info"), ("GET", "/")):
        r = httpx.request(
            method,
            f"{open_service}{path}",
            json={"spec": short_spec(1.0)} if method == "POST" else None,
            headers={"Host": f"attacker.example:{port}"},
        )
        assert r.status_code == 400, (method, path, r.status_code, r.text)
    assert httpx.get(f"{open_service}/api/runs").json() == before  # no run was started


def test_the_loopback_names_are_served(open_service):
    port = urlsplit(open_service).port
    for host in ("127.0.0.1", "localhost", "[::1]"):
        r = httpx.get(f"{open_service}/api/health", headers={"Host": f"{host}:{port}"})
        assert r.status_code == 200, (host, r.text)


def test_a_cross_origin_call_is_refused_and_a_same_origin_one_served(open_service):
    before = len(httpx.get(f"{open_service}/api/runs").json())
    r = httpx.post(f"{open_service}/api/runs", json={"spec": short_spec(1.0)}, headers={"Origin": EVIL})
    assert r.status_code == 403, r.text
    assert "origin" in r.json()["detail"]
    assert len(httpx.get(f"{open_service}/api/runs").json()) == before
    assert httpx.get(f"{open_service}/api/runs", headers={"Origin": EVIL}).status_code == 403
    # "null" is what a sandboxed frame or a file:// page sends
    assert httpx.get(f"{open_service}/api/info", headers={"Origin": "null"}).status_code == 403
    same = httpx.post(f"{open_service}/api/runs", json={"spec": short_spec(1.0)}, headers={"Origin": open_service})
    assert same.status_code == 201, same.text


def test_a_cross_origin_stream_is_refused(open_service):
    run_id = _run(open_service)
    ws_url = "ws" + open_service[len("http") :] + f"/api/runs/{run_id}/stream"

    async def connect(origin: str) -> dict:
        async with websockets.connect(ws_url, origin=origin, open_timeout=10) as ws:
            return json.loads(await ws.recv())

    with pytest.raises(websockets.exceptions.InvalidStatus) as refused:
        asyncio.run(connect(EVIL))
    assert refused.value.response.status_code == 403
    assert asyncio.run(connect(open_service))["type"] == "hello"  # the dashboard's own origin
    sse = httpx.get(f"{open_service}/api/runs/{run_id}/sse", headers={"Origin": EVIL})
    assert sse.status_code == 403


def test_allowed_origins_and_hosts_are_settable(tmp_path):
    with running_server(tmp_path, allowed_origins=["https://ops.example"], allowed_hosts=["quad.lan"]) as (url, _):
        port = urlsplit(url).port
        assert httpx.get(f"{url}/api/runs", headers={"Origin": "https://ops.example"}).status_code == 200
        assert httpx.get(f"{url}/api/runs", headers={"Origin": EVIL}).status_code == 403
        assert httpx.get(f"{url}/api/health", headers={"Host": f"quad.lan:{port}"}).status_code == 200
        assert httpx.get(f"{url}/api/health", headers={"Host": f"quad.lan.evil:{port}"}).status_code == 400


def test_info_names_no_path_without_the_token(open_service, locked_service):
    url, server = locked_service
    data_dir = str(server.app.state.settings.data_dir)
    for base in (open_service, url):
        info = httpx.get(f"{base}/api/info")
        assert info.status_code == 200
        assert info.json()["data_dir"] is None
        assert "/" not in str({k: v for k, v in info.json().items() if k not in ("docs_url", "viewer_url")})
    wrong = httpx.get(f"{url}/api/info", headers={"Authorization": "Bearer nope"}).json()
    assert wrong["data_dir"] is None
    given = httpx.get(f"{url}/api/info", headers={"Authorization": f"Bearer {TOKEN}"}).json()
    assert given["data_dir"] == data_dir
