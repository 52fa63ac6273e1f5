"""Who may talk to the service, checked before a route runs (ASGI middleware, outermost first):

1. Host: Starlette's TrustedHostMiddleware with the names the service is reached by (the loopback
   names, the bind address, `allowed_hosts`). A page on another site that re-points its own name at
   127.0.0.1 (DNS rebinding) sends its own name as Host and gets a 400.
2. Origin: a browser names the page behind every cross-origin request and every WebSocket in
   `Origin`. A request that carries one must come from the service's own origin (scheme and Host of
   the request itself) or one of `allowed_origins`; any other is refused (403), the streams and the 3D
   view included. A request without Origin is not from a browser page (curl, scripts): the token
   guards those.
3. Token: with a token configured, a state-changing request (any method but GET, HEAD, OPTIONS) under
   /api must carry it before its body is read, so an unauthenticated upload costs the service no
   memory; an upload while no token is configured is refused the same way. The routes check the same
   again through their dependencies (quadftc.api.deps), which also document it in the OpenAPI schema.
"""

from __future__ import annotations

import hmac
import socket
from collections.abc import Sequence
from urllib.parse import urlsplit

from starlette.applications import Starlette
from starlette.datastructures import Headers
from starlette.middleware.trustedhost import TrustedHostMiddleware
from starlette.responses import JSONResponse
from starlette.types import ASGIApp, Receive, Scope, Send
from starlette.websockets import WebSocketClose

from quadftc.api.settings import Settings

LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "[::1]")
WILDCARD_BINDS = ("0.0.0.0", "::", "")
SAFE_METHODS = ("GET", "HEAD", "OPTIONS")
UPLOAD_PATH = "/api/plants"
TOKEN_REQUIRED = "a valid bearer token is required (Authorization: Bearer <token>)"
UPLOADS_DISABLED = "FMU upload is disabled while no token is configured (set QUADFTC_TOKEN)"


def allowed_hosts(settings: Settings) -> list[str]:
    """The Host names a request may carry: loopback, the bind address, the configured extras; bound to
    every interface, also this machine's own names."""
    hosts = [*LOOPBACK_HOSTS, *settings.allowed_hosts]
    bind = settings.host
    if bind in WILDCARD_BINDS:
        hosts += [socket.gethostname(), socket.getfqdn()]
    else:
        hosts.append(f"[{bind}]" if ":" in bind else bind)
    return list(dict.fromkeys(h.lower() for h in hosts if h))


def valid_token(settings: Settings, given: str | None) -> bool:
    """Whether `given` is the configured token (compared in constant time); True when none is set."""
    if not settings.auth_enabled:
        return True
    assert settings.token is not None  # auth_enabled says so
    return given is not None and hmac.compare_digest(given.encode(), settings.token.get_secret_value().encode())


def bearer(headers: Headers) -> str | None:
    """The token of an `Authorization: Bearer <token>` header, if there is one."""
    scheme, _, value = headers.get("authorization", "").partition(" ")
    return value.strip() if scheme.lower() == "bearer" and value.strip() else None


def same_origin(origin: str, host: str | None) -> bool:
    """Whether a browser's Origin names the service as the request reached it (its Host header)."""
    parts = urlsplit(origin)
    return parts.scheme in ("http", "https") and host is not None and parts.netloc.lower() == host.lower()


class OriginGuard:
    """Refuses HTTP requests and WebSockets whose Origin is neither the service's own nor allowed."""

    def __init__(self, app: ASGIApp, allowed: Sequence[str] = ()) -> None:
        self.app = app
        self.allowed = {o.rstrip("/").lower() for o in allowed}

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        headers = Headers(scope=scope)
        origin = headers.get("origin")
        if origin is None or origin.rstrip("/").lower() in self.allowed or same_origin(origin, headers.get("host")):
            await self.app(scope, receive, send)
            return
        if scope["type"] == "websocket":  # closing before the handshake answers the upgrade with a 403
            await WebSocketClose(code=1008, reason="cross-origin WebSocket refused")(scope, receive, send)
            return
        detail = f"cross-origin request refused: the origin {origin!r} is not allowed (settings: allowed_origins)"
        await JSONResponse({"detail": detail}, status_code=403)(scope, receive, send)


class TokenGate:
    """With a token configured, a state-changing /api request without it ends before its body is read."""

    def __init__(self, app: ASGIApp, settings: Settings) -> None:
        self.app = app
        self.settings = settings

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope["method"] in SAFE_METHODS or not scope["path"].startswith("/api/"):
            await self.app(scope, receive, send)
            return
        refusal = self._refusal(scope)
        if refusal is None:
            await self.app(scope, receive, send)
            return
        code, detail = refusal
        headers = {"WWW-Authenticate": "Bearer"} if code == 401 else None
        await JSONResponse({"detail": detail}, status_code=code, headers=headers)(scope, receive, send)

    def _refusal(self, scope: Scope) -> tuple[int, str] | None:
        if not self.settings.auth_enabled:
            is_upload = scope["method"] == "POST" and scope["path"].rstrip("/") == UPLOAD_PATH
            return (403, UPLOADS_DISABLED) if is_upload else None
        if valid_token(self.settings, bearer(Headers(scope=scope))):
            return None
        return 401, TOKEN_REQUIRED


def add_guards(app: Starlette, settings: Settings) -> None:
    """Put the three checks in front of `app`, Host outermost (the last middleware added runs first)."""
    app.add_middleware(TokenGate, settings=settings)
    app.add_middleware(OriginGuard, allowed=settings.allowed_origins)
    app.add_middleware(TrustedHostMiddleware, allowed_hosts=allowed_hosts(settings), www_redirect=False)
