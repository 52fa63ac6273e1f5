"""Fixtures of the view and dashboard tests: one real flight, the real service, a real browser.

The browser is Debian's chromium (`.ci/run` installs it) driven by Playwright; Playwright's own
browser download (`playwright install`) is never used. Screenshots go to artifacts/web/ (gitignored).
"""

from __future__ import annotations

import os
import re
import threading
import time
from pathlib import Path
from types import SimpleNamespace

import pytest
from tests.web.helpers import INJECT_AT_K

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
ARTIFACTS = Path(__file__).resolve().parents[2] / "artifacts" / "web"


@pytest.fixture(scope="session")
def flight(quadrotor_fmu):
    """The paper's fault scenario flown in-process (FMU and controller), with one fault injected while
    it flies, as the service does: rows, events (3 scheduled, 1 injected) and the spec."""
    from quadftc.engine.inprocess import InProcessRun
    from quadftc.sim.presets import preset
    from quadftc.sim.scenario import RotorLoE

    run = InProcessRun(preset("paper-fault"), fmu_path=quadrotor_fmu)
    try:
        while not run.done:
            if run.k == INJECT_AT_K:
                run.add_fault(RotorLoE(rotor=2, effectiveness=0.95))
            run.step()
    finally:
        run.close()
    assert run.status.value == "finished", run.error
    return SimpleNamespace(
        spec=run.spec, rows=run.telemetry.data.copy(), events=list(run.events), dt=run.dt, n_steps=run.n_steps
    )


@pytest.fixture
def artifacts(request) -> Path:
    path = ARTIFACTS / re.sub(r"[^A-Za-z0-9_.-]+", "_", request.node.name)
    path.mkdir(parents=True, exist_ok=True)
    return path


@pytest.fixture(scope="session")
def browser():
    sync_api = pytest.importorskip("playwright.sync_api", reason="pip install playwright (the test extra)")
    if not os.access(CHROMIUM, os.X_OK):
        pytest.skip(f"{CHROMIUM} missing (apt-get install chromium; .ci/run does)")
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        try:
            yield b
        finally:
            b.close()


@pytest.fixture
def page(browser):
    context = browser.new_context(viewport={"width": 1500, "height": 1100}, accept_downloads=True)
    pg = context.new_page()
    pg.console_log = []
    pg.on("console", lambda m: pg.console_log.append(f"{m.type}: {m.text}"))
    pg.on("pageerror", lambda e: pg.console_log.append(f"pageerror: {e}"))
    try:
        yield pg
    finally:
        context.close()


@pytest.fixture(scope="module")
def service(tmp_path_factory):
    """The real service (uvicorn on a free port, in-process engine: FMU + controller) with the 3D view
    plugged in as its viewer, exactly as the lifespan runs it."""
    from quadftc.api.server import make_server
    from quadftc.api.settings import Settings
    from quadftc.plant.build import default_fmu
    from quadftc.viz.service_actions import RunManagerActions
    from quadftc.viz.view import FlightView

    default_fmu()  # the built-in plant's build (cached): compiling it is no part of a run's start-up
    view = FlightView(host="127.0.0.1", port=0, start=False)  # the lifespan starts and stops it
    settings = Settings(data_dir=tmp_path_factory.mktemp("data"), host="127.0.0.1", port=0, viser_port=None)
    server = make_server(settings, viewer=view, viewer_actions=RunManagerActions)
    thread = threading.Thread(target=server.run, name="test-uvicorn", daemon=True)
    thread.start()
    deadline = time.monotonic() + 30
    while not server.started:
        if time.monotonic() > deadline or not thread.is_alive():
            raise RuntimeError("the service did not start within 30 s")
        time.sleep(0.05)
    manager = server.app.state.manager
    assert isinstance(view.actions, RunManagerActions)  # the lifespan plugged the service's actions in
    try:
        yield SimpleNamespace(url=server.url, view=view, app=server.app, manager=manager)
    finally:
        server.should_exit = True
        thread.join(timeout=60)
