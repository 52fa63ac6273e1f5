"""The FastAPI application: routers under /api, OpenAPI at /docs, the dashboard at /.

/docs (Swagger UI) and /redoc load their scripts and styles from the service itself
(fastapi-offline ships them), so the API's documentation works on a machine without internet.

Long-lived parts are built and ended in the lifespan, each with one owner, ended in reverse order:
the store (database writer), the Zenoh peer and the viewer (quadftc.api.parts; the caller plugs the
viewer in), the stream hub, and the run manager, whose shutdown stops every live run (they end as
`stopped`) and waits for their last rows to reach the database before the store closes.
"""

from __future__ import annotations

import asyncio
import logging
import re
from collections.abc import AsyncIterator, Awaitable, Callable, Iterator, Sequence
from contextlib import AsyncExitStack, asynccontextmanager
from typing import Any

from fastapi import FastAPI, Request, Response
from fastapi.encoders import jsonable_encoder
from fastapi.exception_handlers import http_exception_handler
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from fastapi.staticfiles import StaticFiles
from fastapi_offline import FastAPIOffline
from starlette.exceptions import HTTPException as StarletteHTTPException

from quadftc.api.campaigns import CampaignManager
from quadftc.api.errors import Conflict, Invalid, NoRoom, NotFound
from quadftc.api.guard import add_guards
from quadftc.api.parts import Viewer, ViewerActionsFactory, ViewerFactory, make_bus
from quadftc.api.plants import PlantRegistry
from quadftc.api.routes import campaigns, charts, faults, plants, runs, scenarios, system, telemetry
from quadftc.api.runs import RunManager
from quadftc.api.schemas import RunCreate
from quadftc.api.settings import Settings
from quadftc.api.streams import StreamHub
from quadftc.api.view_proxy import router as view_router
from quadftc.api.view_proxy import session_router as view_session_router
from quadftc.engine import ENGINES, REALTIME_ENGINES, EngineFactory
from quadftc.store import Store
from quadftc.store.sqlite import finite_json, private_folder

log = logging.getLogger(__name__)


def _started(stack: AsyncExitStack, part: object) -> None:
    """Start a part that has start(), and have the stack stop it."""
    if part is None:
        return
    if hasattr(part, "start"):
        part.start()
    if hasattr(part, "stop"):
        stack.callback(part.stop)


@asynccontextmanager
async def lifespan(app: FastAPI) -> AsyncIterator[None]:
    s: Settings = app.state.settings
    async with AsyncExitStack() as stack:
        private_folder(s.data_dir)  # made 0700 before anything is written in it
        store = Store(s.db_path)
        store.open()
        stack.callback(store.close)
        bus = make_bus(s)
        _started(stack, bus)
        viewer = _viewer(app, s)
        _started(stack, viewer)
        hub = StreamHub(asyncio.get_running_loop(), max_per_run=s.max_stream_subscribers)
        stack.callback(hub.close)
        plant_registry = PlantRegistry(s, store, bus)
        manager = RunManager(
            s, store, hub, app.state.engine_factory, plant_registry.ref, viewer, app.state.realtime_engine_factory
        )
        if viewer is not None and hasattr(viewer, "actions") and app.state.viewer_actions is not None:
            viewer.actions = app.state.viewer_actions(manager)
        stack.push_async_callback(asyncio.to_thread, manager.shutdown)
        campaign_manager = CampaignManager(s, plant_registry)
        campaign_manager.start()
        stack.push_async_callback(asyncio.to_thread, campaign_manager.stop)
        app.state.campaigns = campaign_manager
        app.state.store, app.state.hub, app.state.viewer = store, hub, viewer
        app.state.plants, app.state.manager = plant_registry, manager
        app.state.startup_run_ids = [manager.create(r)["id"] for r in app.state.startup_runs]
        yield


def _viewer(app: FastAPI, settings: Settings) -> Viewer | None:
    if app.state.viewer is not None:
        return app.state.viewer
    factory = app.state.viewer_factory
    return None if factory is None else factory(settings)


def create_app(
    settings: Settings | None = None,
    engine_factory: EngineFactory | None = None,
    viewer: Viewer | None = None,
    startup_runs: Sequence[RunCreate] = (),
    viewer_factory: ViewerFactory | None = None,
    viewer_actions: ViewerActionsFactory | None = None,
) -> FastAPI:
    """The app. A view is plugged in either built (`viewer`) or built in the lifespan from the
    settings (`viewer_factory`); `viewer_actions(manager)` gives it what its GUI calls back into."""
    settings = settings or Settings()
    app = FastAPIOffline(
        title="quadftc",
        summary="Co-simulation of fault-tolerant quadrotor control",
        lifespan=lifespan,
        max_body_size=settings.max_body_bytes,
    )
    app.state.settings = settings
    app.state.engine_factory = engine_factory or ENGINES[settings.engine]
    # a given factory flies every run; the process engine has its own way for real-time runs
    default_process = engine_factory is None and settings.engine == "process"
    app.state.realtime_engine_factory = REALTIME_ENGINES[settings.realtime_loops] if default_process else None
    app.state.viewer = viewer
    app.state.viewer_factory = viewer_factory
    app.state.viewer_actions = viewer_actions
    app.state.startup_runs = list(startup_runs)
    routers = (runs.router, faults.router, telemetry.router, scenarios.router, charts.router, system.router)
    for router in (*routers, telemetry.columns_router, campaigns.router):
        app.include_router(router, prefix="/api")
    app.include_router(view_session_router, prefix="/api")
    app.include_router(view_router)  # the 3D view at /view/, before the dashboard's catch-all mount at /
    upload_body = settings.max_upload_bytes * 4 // 3 + 64 * 1024  # base64 plus the JSON around it
    app.include_router(plants.router, prefix="/api", max_body_size=upload_body)
    for error, code in ((NotFound, 404), (Conflict, 409), (Invalid, 422), (NoRoom, 507)):
        app.add_exception_handler(error, _answer(code))
    # Starlette types a handler as taking any Exception, though it calls each with the class it is
    # registered for: a handler typed for its own class does not match that signature.
    app.add_exception_handler(RequestValidationError, _invalid_request)  # type: ignore[arg-type]
    app.add_exception_handler(StarletteHTTPException, _http_error)  # type: ignore[arg-type]
    generate = app.openapi
    # Replacing the method is how FastAPI has an app customise its schema; mypy forbids it on any method.
    app.openapi = lambda: _openapi(app, generate)  # type: ignore[method-assign]
    _mount_dashboard(app)
    add_guards(app, settings)
    return app


def _answer(code: int) -> Callable[[Request, Exception], Awaitable[JSONResponse]]:
    async def handler(request: Request, exc: Exception) -> JSONResponse:
        return JSONResponse({"detail": str(exc)}, status_code=code)

    return handler


async def _invalid_request(request: Request, exc: RequestValidationError) -> JSONResponse:
    """FastAPI's 422, but a NaN or infinity echoed back from the input does not break the JSON."""
    return JSONResponse({"detail": finite_json(jsonable_encoder(exc.errors()))}, status_code=422)


async def _http_error(request: Request, exc: StarletteHTTPException) -> Response:
    """FastAPI's answer, but a 405 lists in `Allow` the methods the API documents for the path
    (Starlette names those of one route only: GET and DELETE /api/runs/{id} are two routes, and the
    dashboard's mount at / answers GET, HEAD for any path)."""
    if exc.status_code == 405:
        allowed = _allowed_methods(request.app, request.url.path)
        if allowed:
            exc = StarletteHTTPException(405, exc.detail, headers={"Allow": ", ".join(allowed)})
    return await http_exception_handler(request, exc)


def _allowed_methods(app: FastAPI, path: str) -> list[str]:
    patterns = getattr(app.state, "path_methods", None)
    if patterns is None:
        patterns = app.state.path_methods = [
            (re.compile("^" + re.sub(r"\\\{[^/]+?\\\}", "[^/]+", re.escape(template)) + "$"), {m.upper() for m in ops})
            for template, ops in app.openapi().get("paths", {}).items()
        ]
    methods = set().union(*(ms for pattern, ms in patterns if pattern.match(path)))
    if "GET" in methods:
        methods.add("HEAD")
    return sorted(methods)


def _openapi(app: FastAPI, generate: Callable[[], dict[str, Any]]) -> dict[str, Any]:
    """FastAPI's OpenAPI document, patched once. A tagged union's tag (e.g. a fault's `kind`) is
    listed as required in each member: pydantic leaves it optional (it has a default, the member's
    own tag), but a body without it cannot be told apart and is refused. Errors are JSON, also on
    an endpoint whose success is another media type (the event stream)."""
    if app.openapi_schema is not None:
        return app.openapi_schema
    doc = generate()
    components = doc.get("components", {}).get("schemas", {})
    for node in _walk(doc):
        union = node.get("discriminator")
        if not isinstance(union, dict):
            continue
        tag = union.get("propertyName")
        for ref in union.get("mapping", {}).values():
            member = components.get(ref.rsplit("/", 1)[-1])
            if member is not None and tag not in member.setdefault("required", []):
                member["required"].insert(0, tag)
    for operation in (op for ops in doc.get("paths", {}).values() for op in ops.values()):
        for code, response in operation.get("responses", {}).items():
            content = response.get("content", {})
            if code.startswith("4") and content and "application/json" not in content:
                response["content"] = {"application/json": next(iter(content.values()))}
    return doc


def _walk(node: object) -> Iterator[dict]:
    if isinstance(node, dict):
        yield node
        for value in node.values():
            yield from _walk(value)
    elif isinstance(node, list):
        for value in node:
            yield from _walk(value)


def _mount_dashboard(app: FastAPI) -> None:
    from quadftc.resources import web_dir

    try:
        web = web_dir()
    except FileNotFoundError:
        log.warning("no dashboard folder: / serves nothing")
        return
    if (web / "index.html").is_file():
        app.mount("/", StaticFiles(directory=web, html=True), name="dashboard")
