"""The service itself: liveness and what it is running with."""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

from fastapi import APIRouter, Request

from quadftc.api.deps import AppSettings, Manager
from quadftc.api.schemas import ServiceInfo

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
    viewer = request.app.state.viewer
    return ServiceInfo(
        version=_version(),
        data_dir=str(settings.data_dir),
        auth=settings.auth_enabled,
        live_runs=manager.live_count(),
        max_live_runs=settings.max_live_runs,
        viewer_url=getattr(viewer, "url", None),
        docs_url="/docs",
    )
