"""Request dependencies: the lifespan-owned parts, and the bearer-token check."""

from __future__ import annotations

import hmac
from typing import Annotated

from fastapi import Depends, HTTPException, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from quadftc.api.plants import PlantRegistry
from quadftc.api.runs import RunManager
from quadftc.api.settings import Settings


def _settings(request: Request) -> Settings:
    return request.app.state.settings


def _manager(request: Request) -> RunManager:
    return request.app.state.manager


def _plants(request: Request) -> PlantRegistry:
    return request.app.state.plants


AppSettings = Annotated[Settings, Depends(_settings)]
Manager = Annotated[RunManager, Depends(_manager)]
Plants = Annotated[PlantRegistry, Depends(_plants)]

_bearer = HTTPBearer(auto_error=False, description="required by state-changing endpoints when a token is configured")


def require_token(
    settings: AppSettings, credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)]
) -> None:
    """With a token configured, a state-changing request must carry `Authorization: Bearer <token>`."""
    token = settings.token
    if token is None or not settings.auth_enabled:
        return
    expected = token.get_secret_value().encode()
    given = b"" if credentials is None else credentials.credentials.encode()
    if not hmac.compare_digest(given, expected):
        raise HTTPException(
            401,
            "a valid bearer token is required (Authorization: Bearer <token>)",
            headers={"WWW-Authenticate": "Bearer"},
        )


Authorized = Depends(require_token)


def require_uploads(settings: AppSettings) -> None:
    """Uploads bring native code: refused outright while no token guards them."""
    if not settings.auth_enabled:
        raise HTTPException(403, "FMU upload is disabled while no token is configured (set QUADFTC_TOKEN)")


UploadsEnabled = Depends(require_uploads)
