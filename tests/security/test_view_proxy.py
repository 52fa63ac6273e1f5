"""The 3D view is served through the service's own port (/view/), its WebSocket relayed to viser on
loopback: behind the service's Host and Origin checks and, with a token, the token (a cookie the
service sets for it, since a browser's WebSocket carries no Authorization header)."""

from __future__ import annotations

import asyncio
from urllib.parse import urlsplit

import httpx
import pytest
import viser
import websockets
from tests.service.helpers import TOKEN, running_server

from quadftc.viz.view import FlightView

PROTOCOL = f"viser-v{viser.__version__}"  # what viser's own client offers


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    """(url, view) of an open service and (url, view) of one with a token, each with the real view."""
    views = [FlightView(host="127.0.0.1", port=0, start=False) for _ in range(2)]
    with (
        running_server(tmp_path_factory.mktemp("open-view"), app_options={"viewer": views[0]}) as (open_url, _),
        running_server(tmp_path_factory.mktemp("locked-view"), app_options={"viewer": views[1]}, token=TOKEN) as (
            locked_url,
            _,
        ),
    ):
        yield (open_url, views[0]), (locked_url, views[1])


def _ws(url: str) -> str:
    return "ws" + url[len("http") :] + "/view"


async def _first_message(url: str, **options) -> bytes | str:
    async with websockets.connect(_ws(url), subprotocols=[PROTOCOL], open_timeout=20, **options) as ws:
        assert ws.subprotocol == PROTOCOL
        return await asyncio.wait_for(ws.recv(), 20)


def test_the_view_page_comes_through_the_service_port(served):
    (url, view), _ = served
    assert view.host == "127.0.0.1" and view.port != urlsplit(url).port
    info = httpx.get(f"{url}/api/info").json()
    assert info["viewer_url"] == "/view/"
    page = httpx.get(f"{url}/view/", timeout=30)
    assert page.status_code == 200 and "Viser" in page.text
    assert httpx.get(f"{url}/view", follow_redirects=False).status_code in (307, 308)


def test_the_view_socket_is_relayed_for_the_service_origin(served):
    (url, _), _ = served
    message = asyncio.run(_first_message(url, origin=url))
    assert isinstance(message, bytes) and message  # viser's scene, msgpack


def test_a_cross_origin_view_socket_is_refused(served):
    (url, _), _ = served
    with pytest.raises(websockets.exceptions.InvalidStatus) as refused:
        asyncio.run(_first_message(url, origin="http://evil.example"))
    assert refused.value.response.status_code == 403
    port = urlsplit(url).port
    with pytest.raises(websockets.exceptions.InvalidStatus) as rebound:
        asyncio.run(_first_message(url, additional_headers={"Host": f"attacker.example:{port}"}))
    assert rebound.value.response.status_code == 400


def test_with_a_token_the_view_socket_needs_it(served):
    _, (url, _) = served
    with pytest.raises(websockets.exceptions.InvalidStatus):
        asyncio.run(_first_message(url, origin=url))
    assert httpx.post(f"{url}/api/view/session").status_code == 401
    session = httpx.post(f"{url}/api/view/session", headers={"Authorization": f"Bearer {TOKEN}"})
    assert session.status_code == 204
    cookie = session.headers["set-cookie"]
    assert "HttpOnly" in cookie and "SameSite=strict" in cookie and TOKEN not in cookie
    value = cookie.split(";", 1)[0]
    assert isinstance(asyncio.run(_first_message(url, origin=url, additional_headers={"Cookie": value})), bytes)
    bearer = {"Authorization": f"Bearer {TOKEN}"}
    assert isinstance(asyncio.run(_first_message(url, additional_headers=bearer)), bytes)
    wrong = {"Cookie": "quadftc_view=0000"}
    with pytest.raises(websockets.exceptions.InvalidStatus):
        asyncio.run(_first_message(url, origin=url, additional_headers=wrong))
