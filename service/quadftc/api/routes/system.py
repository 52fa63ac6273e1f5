"""The service itself: liveness and what it is running with."""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

from fastapi import APIRouter, Request

from quadftc.api.deps import AppSettings, Manager
from quadftc.api.guard import bearer, valid_token
from quadftc.api.schemas import ServiceInfo
from quadftc.api.view_proxy import VIEW_PATH

router = APIRouter(tags=["service"])


def _version() -> str:
    try:
        return version("quadftc")
    except PackageNotFoundError:
        return "unknown"


@router.get("/health")
def health() -> dict:
    return {"status": "ok"}


@router.get("/info")
def info(request: Request, settings: AppSettings, manager: Manager) -> ServiceInfo:
    """What the service runs with. The data directory is named only to a client that gives the token
    (a tokenless client learns no server path)."""
    viewer = request.app.state.viewer
    trusted = settings.auth_enabled and valid_token(settings, bearer(request.headers))
    return ServiceInfo(
        version=_version(),
        data_dir=str(settings.data_dir) if trusted else None,
        auth=settings.auth_enabled,
        live_runs=manager.live_count(),
        max_live_runs=settings.max_live_runs,
        viewer_url=VIEW_PATH + "/" if getattr(viewer, "upstream", None) else getattr(viewer, "url", None),
        docs_url="/docs",
    )
