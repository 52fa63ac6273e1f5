"""The 3D view through the service's own port: /view/ forwards HTTP and the WebSocket to the view's
private server on loopback (a view with an `upstream` address, e.g. viser bound to 127.0.0.1).

So the view sits behind the service's checks (quadftc.api.guard: Host, Origin) and, with a token
configured, behind the token too: its WebSocket drives runs (start, faults), so it needs either
`Authorization: Bearer <token>` or the view cookie that POST /api/view/session sets for a client that
gives the token (a browser cannot put a header on a WebSocket; the cookie is HttpOnly and SameSite
Strict, so no other site's page sends it).
"""

from __future__ import annotations

import asyncio
import contextlib
import hashlib
import hmac

import httpx
import websockets
from fastapi import APIRouter, Request, Response, WebSocket, WebSocketException, status
from fastapi.responses import RedirectResponse
from starlette.websockets import WebSocketDisconnect
from websockets.typing import Subprotocol

from quadftc.api.deps import AppSettings, Authorized
from quadftc.api.errors import NotFound
from quadftc.api.guard import bearer, valid_token
from quadftc.api.schemas import problems
from quadftc.api.settings import Settings

VIEW_PATH = "/view"
COOKIE = "quadftc_view"
MAX_MESSAGE = 64 * 1024 * 1024  # the view's scene messages (meshes, plots) can be large
_FORWARDED = ("content-type", "cache-control", "last-modified", "etag")  # the body is passed on decoded

router = APIRouter(include_in_schema=False)
session_router = APIRouter(tags=["service"], responses=problems(401))


def _upstream(state: object) -> str:
    viewer = getattr(state, "viewer", None)
    upstream = getattr(viewer, "upstream", None)
    if not upstream:
        raise NotFound("the service runs without the 3D view")
    return str(upstream).rstrip("/")


def view_cookie(settings: Settings) -> str:
    """The cookie value that stands for the token: derived from it, so the cookie never holds the token."""
    assert settings.token is not None
    return hmac.new(settings.token.get_secret_value().encode(), b"quadftc view", hashlib.sha256).hexdigest()


def may_drive(settings: Settings, websocket: WebSocket) -> bool:
    if not settings.auth_enabled:
        return True
    if valid_token(settings, bearer(websocket.headers)):
        return True
    cookie = websocket.cookies.get(COOKIE, "")
    return hmac.compare_digest(cookie.encode(), view_cookie(settings).encode())


@session_router.post("/view/session", status_code=204, dependencies=[Authorized])
def view_session(settings: AppSettings) -> Response:
    """Let this browser open the 3D view's WebSocket (needed only while a token is configured)."""
    response = Response(status_code=204)
    if settings.auth_enabled:
        response.set_cookie(COOKIE, view_cookie(settings), httponly=True, samesite="strict", path=VIEW_PATH)
    return response


@router.get(VIEW_PATH)
def view_root() -> RedirectResponse:
    return RedirectResponse(VIEW_PATH + "/")


@router.api_route(VIEW_PATH + "/{path:path}", methods=["GET", "HEAD"])
async def view_file(path: str, request: Request) -> Response:
    """The view's page and files, fetched from its loopback server."""
    upstream = _upstream(request.app.state)
    headers = {k: v for k, v in request.headers.items() if k.lower() == "accept"}
    async with httpx.AsyncClient(timeout=30) as client:
        try:
            answer = await client.request(
                request.method, f"{upstream}/{path}", params=request.query_params, headers=headers
            )
        except httpx.HTTPError:
            return Response("the 3D view does not answer", status_code=502, media_type="text/plain")
    kept = {k: v for k, v in answer.headers.items() if k.lower() in _FORWARDED}
    return Response(answer.content, status_code=answer.status_code, headers=kept)


async def view_socket(websocket: WebSocket) -> None:
    """The view's WebSocket, relayed both ways message by message."""
    settings: Settings = websocket.app.state.settings
    try:
        upstream = _upstream(websocket.app.state)
    except NotFound as exc:
        raise WebSocketException(status.WS_1008_POLICY_VIOLATION, str(exc)) from None
    if not may_drive(settings, websocket):
        raise WebSocketException(status.WS_1008_POLICY_VIOLATION, "the 3D view needs the token")
    offered = [Subprotocol(p) for p in websocket.scope.get("subprotocols", [])]
    target = "ws" + upstream[len("http") :]
    try:
        up = await websockets.connect(
            target, subprotocols=offered or None, max_size=MAX_MESSAGE, compression=None, open_timeout=10
        )
    except (OSError, websockets.exceptions.WebSocketException, TimeoutError):
        raise WebSocketException(status.WS_1011_INTERNAL_ERROR, "the 3D view does not answer") from None
    async with up:
        await websocket.accept(subprotocol=up.subprotocol)
        relays = {asyncio.ensure_future(_down(up, websocket)), asyncio.ensure_future(_up(websocket, up))}
        try:
            await asyncio.wait(relays, return_when=asyncio.FIRST_COMPLETED)
        finally:
            for relay in relays:
                relay.cancel()
            for relay in relays:
                with contextlib.suppress(asyncio.CancelledError, Exception):
                    await relay
    with contextlib.suppress(RuntimeError, WebSocketDisconnect):
        await websocket.close()


async def _down(up: websockets.ClientConnection, websocket: WebSocket) -> None:
    async for message in up:
        if isinstance(message, bytes):
            await websocket.send_bytes(message)
        else:
            await websocket.send_text(message)


async def _up(websocket: WebSocket, up: websockets.ClientConnection) -> None:
    while True:
        message = await websocket.receive()
        if message["type"] == "websocket.disconnect":
            return
        data = message.get("bytes")
        if data is None:
            data = message.get("text")
        if data is not None:
            await up.send(data)


router.add_api_websocket_route(VIEW_PATH, view_socket)
router.add_api_websocket_route(VIEW_PATH + "/", view_socket)
