"""The FastAPI application: routers under /api, OpenAPI at /docs, the dashboard at /.

Long-lived parts are built and ended in the lifespan, each with one owner, ended in reverse order:
the store (database writer), the Zenoh peer and the viewer (seams, service.api.parts), the stream
hub, and the run manager, whose shutdown stops every live run (they end as `stopped`) and waits
for their last rows to reach the database before the store closes.
"""

from __future__ import annotations

import asyncio
import logging
from contextlib import AsyncExitStack, asynccontextmanager

from fastapi import FastAPI, Request
from fastapi.encoders import jsonable_encoder
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from fastapi.staticfiles import StaticFiles

from service.api.engine import ENGINES, EngineFactory
from service.api.errors import Conflict, Invalid, NotFound
from service.api.parts import Viewer, make_bus, make_viewer, viewer_actions
from service.api.plants import PlantRegistry
from service.api.routes import faults, plants, runs, scenarios, system, telemetry
from service.api.runs import RunManager
from service.api.schemas import RunCreate
from service.api.settings import Settings
from service.api.streams import StreamHub
from service.store import Store
from service.store.sqlite import finite_json

log = logging.getLogger(__name__)


def _started(stack: AsyncExitStack, part) -> None:
    """Start a part that has start(), and have the stack stop it."""
    if part is None:
        return
    if hasattr(part, "start"):
        part.start()
    if hasattr(part, "stop"):
        stack.callback(part.stop)


@asynccontextmanager
async def lifespan(app: FastAPI):
    s: Settings = app.state.settings
    async with AsyncExitStack() as stack:
        store = Store(s.db_path)
        store.open()
        stack.callback(store.close)
        bus = make_bus(s)
        _started(stack, bus)
        viewer = app.state.viewer if app.state.viewer is not None else make_viewer(s)
        _started(stack, viewer)
        hub = StreamHub(asyncio.get_running_loop())
        stack.callback(hub.close)
        plant_registry = PlantRegistry(s, store, bus)
        manager = RunManager(s, store, hub, app.state.engine_factory, plant_registry.ref, viewer)
        if viewer is not None and hasattr(viewer, "actions"):
            viewer.actions = viewer_actions(manager)
        stack.push_async_callback(asyncio.to_thread, manager.shutdown)
        app.state.store, app.state.hub, app.state.viewer = store, hub, viewer
        app.state.plants, app.state.manager = plant_registry, manager
        app.state.startup_run_ids = [manager.create(r)["id"] for r in app.state.startup_runs]
        yield


def create_app(settings: Settings | None = None, engine_factory: EngineFactory | None = None,
               viewer: Viewer | None = None, startup_runs: list[RunCreate] = ()) -> FastAPI:
    settings = settings or Settings()
    app = FastAPI(title="quadftc", summary="Co-simulation of fault-tolerant quadrotor control",
                  lifespan=lifespan, max_body_size=settings.max_body_bytes)
    app.state.settings = settings
    app.state.engine_factory = engine_factory or ENGINES[settings.engine]
    app.state.viewer = viewer
    app.state.startup_runs = list(startup_runs)
    for router in (runs.router, faults.router, telemetry.router, scenarios.router, system.router):
        app.include_router(router, prefix="/api")
    upload_body = settings.max_upload_bytes * 4 // 3 + 64 * 1024  # base64 plus the JSON around it
    app.include_router(plants.router, prefix="/api", max_body_size=upload_body)
    for error, code in ((NotFound, 404), (Conflict, 409), (Invalid, 422)):
        app.add_exception_handler(error, _answer(code))
    app.add_exception_handler(RequestValidationError, _invalid_request)
    _mount_dashboard(app)
    return app


def _answer(code: int):
    async def handler(request: Request, exc: Exception) -> JSONResponse:
        return JSONResponse({"detail": str(exc)}, status_code=code)

    return handler


async def _invalid_request(request: Request, exc: RequestValidationError) -> JSONResponse:
    """FastAPI's 422, but a NaN or infinity echoed back from the input does not break the JSON."""
    return JSONResponse({"detail": finite_json(jsonable_encoder(exc.errors()))}, status_code=422)


def _mount_dashboard(app: FastAPI) -> None:
    from service.resources import web_dir

    try:
        web = web_dir()
    except FileNotFoundError:
        log.warning("no dashboard folder: / serves nothing")
        return
    if (web / "index.html").is_file():
        app.mount("/", StaticFiles(directory=web, html=True), name="dashboard")
