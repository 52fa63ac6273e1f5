"""Request dependencies: the lifespan-owned parts, and the bearer-token check."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, HTTPException, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from quadftc.api.guard import TOKEN_REQUIRED, UPLOADS_DISABLED, valid_token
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
    if not valid_token(settings, None if credentials is None else credentials.credentials):
        raise HTTPException(401, TOKEN_REQUIRED, headers={"WWW-Authenticate": "Bearer"})


Authorized = Depends(require_token)


def require_uploads(settings: AppSettings) -> None:
    """Uploads bring native code: refused outright while no token guards them."""
    if not settings.auth_enabled:
        raise HTTPException(403, UPLOADS_DISABLED)


UploadsEnabled = Depends(require_uploads)
