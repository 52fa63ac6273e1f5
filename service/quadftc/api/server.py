"""Serving the app with uvicorn: `quadftc serve` and `quadftc demo`.

SIGINT/SIGTERM (uvicorn's handlers) start a clean shutdown: the live streams end first (so
uvicorn is not left waiting on them), then uvicorn closes connections and runs the lifespan's
shutdown, which stops every run, flushes its data and closes the database; the port is freed.
"""

from __future__ import annotations

import logging
import socket
import sys
from collections.abc import Callable, Sequence
from typing import Any

import uvicorn
from fastapi import FastAPI

from quadftc.api.app import create_app
from quadftc.api.schemas import RunCreate
from quadftc.api.settings import Settings
from quadftc.api.view_proxy import VIEW_PATH
from quadftc.store.sqlite import private_folder

log = logging.getLogger(__name__)

DEMO_SCENARIO = "paper-fault"
GRACEFUL_S = 5  # how long uvicorn waits for open requests at shutdown before cancelling them [s; uvicorn takes an int]


class Server(uvicorn.Server):
    """uvicorn's server that reports where it listens once bound, and ends live streams at shutdown."""

    def __init__(self, config: uvicorn.Config, app: FastAPI, on_started: Callable[[Server], None] | None = None):
        super().__init__(config)
        self.app = app
        self.on_started = on_started

    @property
    def port(self) -> int:
        return self.servers[0].sockets[0].getsockname()[1]

    @property
    def url(self) -> str:
        host = self.config.host
        return f"http://{f'[{host}]' if ':' in host else host}:{self.port}"

    async def startup(self, sockets: list[socket.socket] | None = None) -> None:
        await super().startup(sockets)
        if self.started and self.on_started is not None:
            self.on_started(self)

    async def shutdown(self, sockets: list[socket.socket] | None = None) -> None:
        hub = getattr(self.app.state, "hub", None)
        if hub is not None:
            hub.close()
        await super().shutdown(sockets)


def make_server(
    settings: Settings,
    startup_runs: Sequence[RunCreate] = (),
    on_started: Callable[[Server], None] | None = None,
    log_level: str = "info",
    **app_options: Any,
) -> Server:
    app = create_app(settings, startup_runs=startup_runs, **app_options)
    config = uvicorn.Config(
        app,
        host=settings.host,
        port=settings.port,
        lifespan="on",
        timeout_graceful_shutdown=GRACEFUL_S,
        limit_concurrency=settings.max_concurrency,
        log_level=log_level,
    )
    return Server(config, app, on_started=on_started)


def _bus_problem(settings: Settings) -> str | None:
    """Why the service's Zenoh session could not start as configured (a refused endpoint, a taken
    port), said before serving rather than as a failed start-up."""
    from quadftc.api.parts import make_bus
    from quadftc.bus.directory import BusUnavailable, taken_port_problem

    try:
        bus = make_bus(settings)
    except BusUnavailable as exc:
        return str(exc)
    return taken_port_problem(bus.endpoints)


def _print_bus(app: FastAPI) -> None:
    from quadftc.bus.security import plant_credentials_file

    bus = getattr(getattr(app.state, "plants", None), "bus", None)
    if bus is None or not bus.endpoints:
        return
    print(f"  zenoh      {', '.join(bus.endpoints)}", flush=True)
    if bus.credentials_file is not None:  # the path, never the secret in it
        endpoint = bus.endpoints[0]
        # a plant refuses a tls/ endpoint without the CA to check the service against
        tls = bus.cfg.tls
        trust = f" --tls-ca {tls.ca}" if endpoint.startswith("tls/") and tls is not None and tls.ca else ""
        hint = f"quadftc plant --connect {endpoint} --credentials {bus.credentials_file}{trust}"
        print(f"  plants     {hint}", flush=True)
        for name in bus.own_users:  # a plant's own file: that plant alone, confined to its runs
            own = plant_credentials_file(bus.credentials_file, name)
            line = f"quadftc plant --connect {endpoint} --name {name} --credentials {own}{trust}"
            print(f"             {line}", flush=True)


def _print_urls(server: Server) -> None:
    app, url = server.app, server.url
    ws = "ws" + url[len("http") :]
    print(f"quadftc: serving on {url}", flush=True)  # contract: tests and scripts read the port here
    print(f"  API docs   {url}/docs", flush=True)
    print(f"  dashboard  {url}/", flush=True)
    viewer = app.state.viewer
    viewer_url = f"{url}{VIEW_PATH}/" if getattr(viewer, "upstream", None) else getattr(viewer, "url", None)
    if viewer_url:
        print(f"  3D view    {viewer_url}", flush=True)
    _print_bus(app)
    for run_id in getattr(app.state, "startup_run_ids", []):
        print(f"  run        {url}/api/runs/{run_id}", flush=True)
        print(f"  telemetry  {url}/api/runs/{run_id}/telemetry?format=csv", flush=True)
        print(f"  live       {ws}/api/runs/{run_id}/stream", flush=True)
    s = app.state.settings
    print(f"  data       {s.data_dir}" + ("  (token required for changes)" if s.auth_enabled else ""), flush=True)


def serve(settings: Settings, demo: bool = False, **app_options: Any) -> int:
    """Serve until SIGINT/SIGTERM; app_options go to create_app (e.g. the view: viewer_factory,
    viewer_actions). The exit status."""
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    # the 3D view's private port, not for users: viser's websockets server, and the /view/ proxy's
    # requests to it
    for name in ("websockets.server", "httpx"):
        logging.getLogger(name).setLevel(logging.WARNING)
    if settings.host not in ("127.0.0.1", "localhost", "::1") and not settings.auth_enabled:
        log.warning(
            "listening on %s without a token: anyone who reaches it can start and stop runs (set QUADFTC_TOKEN)",
            settings.host,
        )
    private_folder(settings.data_dir)  # before anything (the bus's credentials) is made in it
    problem = _bus_problem(settings)
    if problem is not None:
        print(f"quadftc: {problem}", file=sys.stderr)
        return 2
    runs = [RunCreate(scenario=DEMO_SCENARIO, mode="realtime")] if demo else []
    server = make_server(settings, startup_runs=runs, on_started=_print_urls, **app_options)
    try:
        server.run()
    except KeyboardInterrupt:  # uvicorn re-raises the SIGINT it handled, after the clean shutdown
        return 130
    if not server.started:
        print("quadftc: the server did not start (see the log above)", file=sys.stderr)
        return 1
    return 0
