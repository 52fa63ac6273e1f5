"""The dashboard and the 3D view in a real browser against the real service (FMU + controller).

One paper-fault run is started from the dashboard's form, a fault is injected from its panel, and the
run is followed to its end; the viser page is opened and seen to connect. Screenshots are saved under
artifacts/web/<test>/ for a human to look at.
"""

from __future__ import annotations

import csv
import io

import httpx
import numpy as np
import pytest
from tests.web.helpers import wait_for

from quadftc.sim.telemetry import COLUMNS, span
from quadftc.viz.geometry import rotor_colour

pytestmark = [pytest.mark.browser, pytest.mark.realtime, pytest.mark.slow]

expect = pytest.importorskip("playwright.sync_api", reason="pip install playwright (the test extra)").expect

SPEED = 3.0  # realtime x3: the 30 s paper run takes 10 s of wall time, time enough to inject a fault


@pytest.fixture(scope="module")
def dashboard_run(service, browser, tmp_path_factory):
    """Drive the dashboard once: start paper-fault, try an empty and an out-of-range effectiveness,
    inject rotor 3 at the default 97 % from the fault panel, wait for the end. Returns what the later
    tests check (ids, the injected event, screenshots)."""
    from tests.web.conftest import ARTIFACTS

    out = ARTIFACTS / "dashboard"
    out.mkdir(parents=True, exist_ok=True)
    context = browser.new_context(viewport={"width": 1500, "height": 1100}, accept_downloads=True)
    page = context.new_page()
    log = []
    page.on("console", lambda m: log.append(f"{m.type}: {m.text}"))
    page.on("pageerror", lambda e: log.append(f"pageerror: {e}"))
    try:
        page.goto(service.url + "/")
        page.wait_for_selector("body[data-ready='1']", timeout=15_000)
        assert page.input_value("#scenario") == "paper-fault"  # the default
        page.select_option("#mode", "realtime")
        page.fill("#speed", str(SPEED))
        page.click("#start-btn")
        page.wait_for_function("document.querySelector('#run-status').textContent === 'running'", timeout=30_000)
        run_id = page.inner_text("#run-id")
        page.wait_for_function("document.querySelector('#stream-state').textContent === 'stream: live'", timeout=10_000)
        page.wait_for_function("state.series.n > 20", timeout=15_000)  # rows arrive on the stream

        page.select_option("#fault-kind", "rotor_loe")
        page.select_option("#f-rotor", "3")
        default_eff = page.input_value("#f-eff")
        eff_hint = page.inner_text("[data-testid='eff-hint']")
        # an empty field is an error beside it, and nothing is injected (it once sent 0: a dead rotor)
        page.fill("#f-eff", "")
        page.click("#fault-btn")
        empty_error = page.inner_text("[data-testid='error-f-eff']")
        empty_msg = page.inner_text("#fault-msg")
        page.fill("#f-eff", "1.5")
        page.click("#fault-btn")
        range_error = page.inner_text("[data-testid='error-f-eff']")
        events_after_bad = page.locator("#events tbody tr[data-kind='rotor_loe']").count()
        page.fill("#f-eff", default_eff)  # the default: a 3 % loss, inside the tolerated envelope
        page.click("#fault-btn")
        page.wait_for_selector("#events tbody tr[data-kind='rotor_loe']", timeout=10_000)
        fault_msg = page.inner_text("#fault-msg")
        page.wait_for_function("parseFloat(document.querySelector('#progress-bar').style.width) >= 40", timeout=30_000)
        page.screenshot(path=str(out / "dashboard-running.png"), full_page=True)

        page.wait_for_function("document.querySelector('#run-status').textContent === 'finished'", timeout=60_000)
        page.wait_for_function("document.querySelector('#run-verdict').dataset.outcome !== ''", timeout=10_000)
        page.wait_for_function("document.querySelector('#progress-bar').style.width === '100%'", timeout=10_000)
        page.wait_for_timeout(400)  # one chart redraw (5 Hz)
        page.screenshot(path=str(out / "dashboard-finished.png"), full_page=True)
        with page.expect_download() as dl:
            page.click("#csv-link")
        csv_text = dl.value.path().read_text()
        result = {
            "run_id": run_id,
            "fault_msg": fault_msg,
            "csv": csv_text,
            "events_text": page.inner_text("#events"),
            "series_n": page.evaluate("state.series.n"),
            "metrics_text": page.inner_text("#metrics"),
            "vehicle": {
                item.get_attribute("data-param"): (item.inner_text(), item.get_attribute("data-source"))
                for item in page.locator("#run-vehicle [data-param]").all()
            },
            "verdict": page.inner_text("#run-verdict"),
            "outcome": page.get_attribute("#run-verdict", "data-outcome"),
            "default_eff": default_eff,
            "eff_hint": eff_hint,
            "empty_error": empty_error,
            "empty_msg": empty_msg,
            "range_error": range_error,
            "events_after_bad": events_after_bad,
            "log": log,
            "dir": out,
        }
    except Exception:  # keep what the page showed and said; pytest prints the captured output
        page.screenshot(path=str(out / "failure.png"), full_page=True)
        print("browser console:", *log, sep="\n  ")
        raise
    finally:
        context.close()
    return result


def test_dashboard_starts_a_run_injects_a_fault_and_follows_it(dashboard_run, service):
    r = dashboard_run
    assert not [line for line in r["log"] if line.startswith(("pageerror", "error"))], r["log"]
    assert r["fault_msg"].startswith("rotor_loe takes effect at k = ")
    events = httpx.get(f"{service.url}/api/runs/{r['run_id']}/events").json()
    injected = [e for e in events if e["source"] == "api"]
    assert [(e["kind"], e["params"]["rotor"], e["params"]["effectiveness"]) for e in injected] == [
        ("rotor_loe", 3, 0.97)  # only the valid one: the empty and out-of-range tries sent nothing
    ]
    assert f"k = {injected[0]['k']} " in r["fault_msg"] + " "
    assert "rotor 3 effectiveness 0.97" in r["events_text"]  # the event list shows it ...
    assert "rotor 1 bias +1.00 N" in r["events_text"]  # ... and the scenario's own faults
    run = httpx.get(f"{service.url}/api/runs/{r['run_id']}").json()
    assert run["status"] == "finished" and run["progress"] == 1.0
    assert r["series_n"] >= 200  # the charts hold the whole run (history + stream)
    assert "RMSE [m]" in r["metrics_text"] and "u_T on its bound [%]" in r["metrics_text"]
    # the built-in plant: Table 1's vehicle, flown by the compiled solver (see test_dashboard_vehicle)
    assert r["vehicle"]["m"] == ("m [kg] 2.618 (Table 1)", "table1")
    assert {source for _, source in r["vehicle"].values()} == {"table1", "compiled"}
    # the verdict is the run's own, shown beside its status
    assert r["outcome"] == run["metrics"]["outcome"] == "recovered"
    assert r["verdict"].startswith("RECOVERED " + run["metrics"]["outcome_reason"])
    # the downloaded CSV is the run's telemetry, every inner step
    table = list(csv.reader(io.StringIO(r["csv"])))
    assert tuple(table[0]) == COLUMNS and len(table) - 1 == run["n_steps"]


def test_dashboard_number_fields_refuse_empty_and_out_of_range_values(dashboard_run):
    r = dashboard_run
    assert r["default_eff"] == "0.97" and "0.85" in r["eff_hint"]  # default inside the envelope, the envelope as a hint
    assert r["empty_error"] == "required" and "nothing was injected" in r["empty_msg"]
    assert r["range_error"] == "must lie in [0.01, 1]"
    assert r["events_after_bad"] == 0


def test_the_3d_scene_marks_the_injected_fault_and_recolours_its_rotor(dashboard_run, service):
    view, run_id = service.view, dashboard_run["run_id"]
    buf = view.run_buffer(run_id)
    assert buf is not None and view.selected == run_id  # the view followed the newest run
    wait_for(lambda: buf.status == "finished", 10, "the view to see the end")
    rows = np.asarray(service.manager.telemetry(run_id, 0, None)[0])
    events = buf.snapshot()[1]
    i = next(j for j, e in enumerate(events) if e["kind"] == "rotor_loe")
    wait_for(lambda: view.node(f"/run/events/{i}") is not None, 5, "the marker")
    k = events[i]["k"]
    np.testing.assert_allclose(view.node(f"/run/events/{i}").position, rows[k, span("p")])
    assert view.node(f"/run/events/{i}/label").text.startswith("rotor_loe: rotor 3 effectiveness 0.97 @")
    # at the end of the run rotor 3 shows its 3 % loss; rotors 1 and 4 the paper's +1 N bias
    wait_for(lambda: tuple(view.node("/quad/rotor_3").color) == rotor_colour(0.97, 0.0), 5, "rotor 3's colour")
    assert tuple(view.node("/quad/rotor_1").color) == rotor_colour(1.0, 1.0)
    assert tuple(view.node("/quad/rotor_2").color) == rotor_colour(1.0, 0.0)
    assert not view.stats()["errors"]


def test_viser_page_connects_and_shows_the_run(service, dashboard_run, page, artifacts):
    view = service.view
    info = httpx.get(f"{service.url}/api/info").json()
    assert info["viewer_url"] == "/view/"  # through the service's own port, not viser's
    page.goto(service.url + info["viewer_url"])
    wait_for(lambda: any("Connected!" in line for line in page.console_log), 20, "viser's client to connect", page=page)
    wait_for(lambda: len(view.server.get_clients()) >= 1, 5, "the server to see the client", page=page)
    page.locator("strong", has_text=dashboard_run["run_id"]).first.wait_for(timeout=10_000)  # the status panel
    page.wait_for_timeout(1500)  # let the software renderer draw the scene
    page.screenshot(path=str(artifacts / "viser-overview.png"))

    # follow camera: the view moves the camera next to the quadrotor
    box = page.get_by_text("Follow camera").first.bounding_box()
    page.mouse.click(box["x"] + box["width"] + 30, box["y"] + box["height"] / 2)
    wait_for(lambda: view.gui_follow.value, 5, "the follow checkbox", page=page)
    page.wait_for_timeout(1500)
    page.screenshot(path=str(artifacts / "viser-follow.png"))
    client = next(iter(view.server.get_clients().values()))
    wait_for(
        lambda: np.linalg.norm(client.camera.look_at - view.node("/quad").position) < 0.5,
        5,
        "the camera to look at the quadrotor",
        page=page,
    )
    assert not [line for line in page.console_log if line.startswith("pageerror")], page.console_log

    page.get_by_text("tracking error").first.scroll_into_view_if_needed()
    page.wait_for_timeout(800)
    page.screenshot(path=str(artifacts / "viser-estimator-panel.png"))
    view.gui_follow.value = False  # GUI state is the server's: leave it as found (a moving camera
    # re-renders every frame, which software WebGL makes slow for the tests that follow)


def test_viser_gui_starts_a_run_and_injects_a_fault(service, dashboard_run, page, artifacts):
    """The view's own GUI drives the service through its actions: start a preset, inject a rotor bias."""
    view, manager = service.view, service.manager
    page.goto(service.url + "/view/")
    wait_for(lambda: len(view.server.get_clients()) >= 1, 20, "viser's client", page=page)
    before = {r["id"] for r in manager.list()}
    # dispatch the click: a pointer click first waits for the page to be "stable", which the software
    # WebGL renderer of a headless chromium on two shared cores makes take 5-15 s
    start = page.get_by_role("button", name="Start run")
    expect(start).to_be_enabled(timeout=15_000)  # the service's actions are plugged in
    start.dispatch_event("click")  # paper-fault, realtime x1 (the GUI's defaults)
    new = wait_for(lambda: {r["id"] for r in manager.list()} - before, 10, "a new run", page=page).pop()
    try:
        wait_for(lambda: view.selected == new and view.run_buffer(new).n > 25, 10, "the view to show it", page=page)
        page.get_by_role("button", name="Inject rotor bias").dispatch_event("click")  # rotor 1, +1 N (defaults)
        ev = wait_for(
            lambda: [e for e in manager.events(new) if e["source"] == "api"], 10, "the injected event", page=page
        )[0]
        assert (ev["kind"], ev["params"]) == ("rotor_bias", {"rotor": 1, "bias_n": 1.0})

        def marker_index():  # the injected event's place in the view's event list
            events = view.run_buffer(new).snapshot()[1]
            return next(((j,) for j, e in enumerate(events) if e["kind"] == "rotor_bias" and e["k"] == ev["k"]), None)

        (idx,) = wait_for(marker_index, 5, "the event in the view", page=page)
        wait_for(lambda: view.node(f"/run/events/{idx}") is not None, 5, "its marker", page=page)
        wait_for(
            lambda: tuple(view.node("/quad/rotor_1").color) == rotor_colour(1.0, 1.0), 5, "rotor 1 purple", page=page
        )
        assert "| rotor_bias | rotor 1 bias +1.00 N |" in view.gui_events.content  # the GUI's event list
        # ... as the browser shows it (a markdown table; the scene's own label may be culled by the camera)
        try:
            page.locator("td", has_text="rotor 1 bias +1.00 N").first.wait_for(timeout=15_000)
        except Exception:  # what the browser did show, next to what the server sent
            print("browser table cells:", page.locator("td").all_inner_texts(), "\nserver:", view.gui_events.content)
            page.screenshot(path=str(artifacts / "failure.png"))
            raise
        page.wait_for_timeout(500)
        page.screenshot(path=str(artifacts / "viser-gui-injected.png"))
    finally:
        manager.stop(new, "test done")
    wait_for(lambda: view.run_buffer(new).status == "stopped", 10, "the view to see the stop", page=page)


def test_dashboard_embeds_the_3d_view(service, dashboard_run, page, artifacts):
    page.goto(service.url + "/")
    page.wait_for_selector("body[data-ready='1']", timeout=15_000)
    page.click("#viewer-toggle")
    frame = page.frame_locator("#viewer-frame")
    frame.get_by_text("Show newest run").first.wait_for(timeout=20_000)
    page.wait_for_timeout(1500)
    page.locator("#viewer").scroll_into_view_if_needed()
    page.screenshot(path=str(artifacts / "dashboard-embedded-view.png"), full_page=True)
