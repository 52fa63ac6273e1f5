"""FlightView with real rows (the paper fault flown through the FMU, one fault injected mid-flight).

The scene is checked server-side through the node handles viser keeps: what exists, where, which
colour. Frames are drawn with render_once() (no drawing thread) unless the test is about threads.
"""

from __future__ import annotations

import math
import threading
import time
from types import SimpleNamespace

import numpy as np
import pytest
from tests.web.helpers import INJECT_AT_K, p_at, wait_for

from quadftc.sim.telemetry import INDEX, span
from quadftc.viz.geometry import euler_zyx_to_wxyz, rotor_colour
from quadftc.viz.scene import HUB_WRENCH_FAULT, TRAIL_CHUNK
from quadftc.viz.view import FlightView

HEALTHY = rotor_colour(1.0, 0.0)


@pytest.fixture
def view():
    v = FlightView(port=0, start=False)
    try:
        yield v
    finally:
        v.close()


def _start(view, flight, run_id="r1"):
    view.on_run_started(run_id, flight.spec.model_dump(mode="json"), None)
    for e in flight.events:
        view.on_event(run_id, e)


def _colours(view):
    return [tuple(view.node(f"/quad/rotor_{i}").color) for i in range(1, 5)]


def test_markers_and_rotor_health_follow_the_flight(view, flight):
    _start(view, flight)
    rows = flight.rows
    by_kind = {e["kind"]: e for e in flight.events}
    k_loe, k_fault = by_kind["rotor_loe"]["k"], by_kind["rotor_bias"]["k"]
    assert k_loe == INJECT_AT_K and k_fault == 750

    for r in rows[:k_loe]:
        view.on_row("r1", r)
    view.render_once()
    assert view.node("/run/reference") is not None
    assert not any(view.node(f"/run/events/{i}") for i in range(4))  # no fault has taken effect yet
    assert _colours(view) == [HEALTHY] * 4

    for r in rows[k_loe : k_fault + 1]:
        view.on_row("r1", r)
    view.render_once()
    events = view.run_buffer("r1").snapshot()[1]
    loe = next(i for i, e in enumerate(events) if e["kind"] == "rotor_loe")
    marker = view.node(f"/run/events/{loe}")
    np.testing.assert_allclose(marker.position, p_at(rows, k_loe))  # where it took effect
    label = view.node(f"/run/events/{loe}/label").text
    assert label == "rotor_loe: rotor 2 effectiveness 0.95 @ 8.00 s"
    # at step 750 the paper's fault: +1 N on rotors 1 and 4, 10 % loss on the wrench
    colours = _colours(view)
    assert colours == [rotor_colour(1.0, 1.0), rotor_colour(0.95, 0.0), HEALTHY, rotor_colour(1.0, 1.0)]
    assert tuple(view.node("/quad/hub").color) == HUB_WRENCH_FAULT
    assert view.node("/quad/rotor_4/label").text == "R4 b=+1.0N"
    for i, e in enumerate(events):
        np.testing.assert_allclose(view.node(f"/run/events/{i}").position, p_at(rows, e["k"]))

    # the quadrotor stands where the last row says, with the attitude of q
    last = rows[k_fault]
    quad = view.node("/quad")
    np.testing.assert_allclose(quad.position, last[span("p")])
    np.testing.assert_allclose(quad.wxyz, euler_zyx_to_wxyz(last[span("q")]))
    thrust = view.node("/quad/thrust").points  # (4, 2, 3) in the body frame, length ∝ command
    lengths = thrust[:, 1, 2] - thrust[:, 0, 2]
    np.testing.assert_allclose(
        lengths / lengths.sum(), last[span("rotor", 4)] / last[span("rotor", 4)].sum(), rtol=1e-5
    )


def test_trail_grows_in_chunks_and_frozen_chunks_are_not_resent(view, flight):
    _start(view, flight)
    rows = flight.rows
    sent = []
    for start in range(0, len(rows), 37):  # a frame every 37 rows
        for r in rows[start : start + 37]:
            view.on_row("r1", r)
        view.render_once()
        sent.append(view.node("/run/trail/0").points.copy())
    n = len(rows)
    assert view.trail.n_points == n
    assert view.trail.n_chunks == math.ceil((n - 1) / TRAIL_CHUNK)
    first = view.node("/run/trail/0").points
    assert first.shape == (TRAIL_CHUNK, 2, 3)
    np.testing.assert_array_equal(sent[-1], sent[len(sent) // 2])  # full chunk: never re-sent
    # the chunks join up into the whole flown path
    segs = np.concatenate([view.node(f"/run/trail/{i}").points for i in range(view.trail.n_chunks)])
    np.testing.assert_allclose(segs[:, 0], rows[:-1, span("p")], atol=1e-5)  # float32 on the wire
    np.testing.assert_allclose(segs[-1, 1], rows[-1, span("p")], atol=1e-5)


def test_on_row_is_cheap(view, flight, record_property):
    _start(view, flight)
    rows = flight.rows
    t0 = time.perf_counter()
    for r in rows:
        view.on_row("r1", r)
    per_row_us = (time.perf_counter() - t0) / len(rows) * 1e6
    record_property("on_row_us", per_row_us)
    print(f"on_row: {per_row_us:.2f} µs per row")
    assert per_row_us < 50.0  # an inner step is 20 ms; the hook must stay far below a controller step
    t0 = time.perf_counter()
    view.render_once()  # the first frame after a whole run: the heaviest one
    record_property("first_frame_ms", (time.perf_counter() - t0) * 1e3)


def test_hooks_from_a_run_thread_while_the_view_draws(flight):
    view = FlightView(port=0, fps=25.0)
    try:
        _start(view, flight)

        def fly():  # ~ 20x real time: 1 ms per 20 ms step, for 1.5 s
            for r in flight.rows:
                view.on_row("r1", r)
                time.sleep(0.001)

        t = threading.Thread(target=fly)
        frames0, t0 = view.stats()["frames"], time.perf_counter()
        t.start()
        t.join()
        fed_s = time.perf_counter() - t0
        display_hz = (view.stats()["frames"] - frames0) / fed_s  # drawn while the rows came in
        wait_for(lambda: view.trail.n_points == len(flight.rows), 5.0, "the trail to catch up")
        wait_for(lambda: view.run_buffer("r1").status == "finished", 5.0, "the end of the run to be seen")
        stats = view.stats()
        print(f"fed {len(flight.rows)} rows in {fed_s:.2f} s, drawn at {display_hz:.1f} Hz; view {stats}")
        assert not stats["errors"]
        assert 20.0 <= display_hz <= 26.0  # smooth is 20-30 Hz; 25 Hz asked, never a catch-up burst
        np.testing.assert_allclose(view.node("/quad").position, flight.rows[-1, span("p")])
    finally:
        view.close()


def test_replay_with_the_time_slider(view, flight):
    _start(view, flight)
    for r in flight.rows:
        view.on_row("r1", r)
    view.on_run_ended("r1", "finished")
    view.render_once()
    assert view.gui_replay.disabled is False
    assert view.gui_replay.max == pytest.approx(flight.rows[-1, INDEX["t"]])

    view._replay_t = 10.0  # what the slider's callback records when a user drags it
    view.render_once()
    idx = int(np.searchsorted(flight.rows[:, INDEX["t"]], 10.0, side="right"))
    assert view.trail.n_points == idx
    np.testing.assert_allclose(view.node("/quad").position, flight.rows[idx - 1, span("p")])
    events = view.run_buffer("r1").snapshot()[1]
    for i, e in enumerate(events):  # the paper's fault (15 s) is hidden again, the injected one shown
        assert view.node(f"/run/events/{i}").visible == (e["k"] <= INJECT_AT_K)
    assert _colours(view) == [HEALTHY, rotor_colour(0.95, 0.0), HEALTHY, HEALTHY]
    assert view.gui_replay.value == pytest.approx(10.0)

    view.gui_play.value = True  # play forward at 1x: 1/fps of sim time per frame
    view.render_once()
    assert view._replay_t == pytest.approx(10.0 + 1.0 / view.fps)
    view._back_to_live()
    view.render_once()
    assert view.trail.n_points == len(flight.rows)


def test_service_run_record_and_end_inferred_from_n_steps(view, flight):
    """The service calls on_run_started with its RunInfo (id, spec, n_steps ...), events may come first."""
    view.on_event("svc", flight.events[0])
    view.on_run_started(SimpleNamespace(id="svc", spec=flight.spec, n_steps=flight.n_steps, dt=flight.dt))
    for r in flight.rows:
        view.on_row("svc", r)
    view.render_once()
    buf = view.run_buffer("svc")
    assert buf.status == "finished" and len(buf.snapshot()[1]) == 1  # the early event was kept
    ref = view.node("/run/reference").points
    np.testing.assert_allclose(ref[0, 0], flight.spec.initial.p, atol=1e-4)  # the spiral starts at p(0)
    assert "finished" in view.gui_status.content


class FakeActions:
    def __init__(self, flight):
        self.flight, self.calls = flight, []

    def start_run(self, preset_name, mode="realtime", speed=1.0):
        self.calls.append(("start_run", preset_name, mode, speed))
        return "new"

    def inject_fault(self, run_id, fault):
        self.calls.append(("inject_fault", run_id, fault))
        return {
            "kind": fault["kind"],
            "k": 12,
            "t": 0.24,
            "params": {k: v for k, v in fault.items() if k not in ("kind", "at_s")},
        }

    def list_runs(self):
        return [{"id": "old", "status": "finished", "scenario": "paper-fault"}]

    def telemetry(self, run_id):
        return self.flight.rows

    def events(self, run_id):
        return self.flight.events


def test_gui_actions_call_the_service_and_replay_loads_a_stored_run(view, flight):
    actions = FakeActions(flight)
    view.actions = actions
    assert view.gui_start.disabled is False

    view.select("old")  # not watched live: loaded through actions.telemetry / events
    view.render_once()
    assert view.trail.n_points == len(flight.rows)
    assert view.node("/run/events/3") is not None and view.gui_replay.disabled is False
    assert "| rotor_loe | rotor 2 effectiveness 0.95 | applied |" in view.gui_events.content

    view.gui_preset.value, view.gui_mode.value = "gust", "lockstep"
    assert view._start() == "started gust as run new"
    assert actions.calls[-1] == ("start_run", "gust", "lockstep", 1.0)

    with pytest.raises(RuntimeError, match="running run"):
        view._inject({"kind": "clear"})  # the shown run has ended
    view.on_run_started("live", flight.spec.model_dump(mode="json"), None)
    view.on_row("live", flight.rows[0])
    view.render_once()
    view.gui_rotor.value, view.gui_eff.value = "3", 0.4
    view._inject({"kind": "rotor_loe", "rotor": int(view.gui_rotor.value), "effectiveness": view.gui_eff.value})
    assert actions.calls[-1] == (
        "inject_fault",
        "live",
        {"kind": "rotor_loe", "rotor": 3, "effectiveness": 0.4, "at_s": None},
    )
    assert view.run_buffer("live").snapshot()[1][-1]["kind"] == "rotor_loe"


def test_a_token_protected_service_gets_a_read_only_view(view):
    """viser has no authentication: with a token configured its GUI must not change anything."""
    from quadftc.viz.service_actions import RunManagerActions

    class Manager:
        settings = SimpleNamespace(auth_enabled=True)

        def create(self, request):  # pragma: no cover - must not be reached
            raise AssertionError("a run was started without the token")

    actions = RunManagerActions(Manager())
    view.actions = actions
    assert view.gui_start.disabled and view.gui_loss.disabled and view.gui_clear.disabled
    with pytest.raises(PermissionError, match="token"):
        actions.start_run("paper-fault")
    with pytest.raises(PermissionError, match="token"):
        actions.inject_fault("r", {"kind": "clear"})
    view.actions = RunManagerActions(SimpleNamespace(settings=SimpleNamespace(auth_enabled=False)))
    assert not view.gui_start.disabled


def test_the_fault_panel_defaults_inside_the_envelope_and_refuses_a_bad_value(view, flight):
    assert view.gui_eff.value == 0.97 and "0.85" in view.gui_eff_hint.content  # a 3 % loss; the envelope beside it
    actions = FakeActions(flight)
    view.actions = actions
    view.on_run_started("live", flight.spec.model_dump(mode="json"), None)
    view.on_row("live", flight.rows[0])
    view.render_once()
    view.gui_eff.value = 1.5  # what a client may send while typing (viser clamps on blur only)
    view._show_next_fault()
    assert "**Effectiveness: must lie in [0, 1]**" in view.gui_next_fault.content
    calls = len(actions.calls)
    with pytest.raises(ValueError, match="nothing injected: Effectiveness must lie in"):
        view._inject(view._rotor_loss())
    assert len(actions.calls) == calls  # nothing reached the service
    view.gui_eff.value = 0.97
    view._show_next_fault()
    assert view.gui_next_fault.content.startswith("Sends: rotor 1 at effectiveness 0.97")


@pytest.fixture(scope="module")
def lost_flight(quadrotor_fmu):
    """The spiral with rotor 1 down to 60 % at 5 s: the vehicle is lost (error past 5 m) at about 8.4 s."""
    from quadftc.engine.inprocess import fly
    from quadftc.sim.presets import preset
    from quadftc.sim.scenario import RotorLoE

    spec = preset("paper-nominal").with_overrides(faults=[RotorLoE(rotor=1, effectiveness=0.6, at_s=5.0)])
    result = fly(spec, fmu_path=quadrotor_fmu)
    assert result.status.value == "lost", result.error
    return result


def test_a_lost_run_is_unmissable_in_the_view(view, lost_flight):
    r = lost_flight
    view.on_run_started("lost", r.spec.model_dump(mode="json"), None)
    for e in r.events:
        view.on_event("lost", e)
    for row in r.telemetry.data:
        view.on_row("lost", row)
    view.gui_follow.value = True
    view.render_once()  # before the service reports the end: the run_lost event already says it
    reason = r.metrics["outcome_reason"]
    mark = view.node("/run/lost")
    assert mark is not None and tuple(mark.color) == (220, 20, 20)
    np.testing.assert_allclose(mark.position, r.telemetry.data[-1, span("p")])  # where it was lost
    assert view.node("/run/lost/label").text == f"VEHICLE LOST: {reason}"
    assert view.gui_status.content.startswith(f"### ⛔ VEHICLE LOST\n{reason}")
    view.on_run_ended("lost", "lost", "lost", reason)
    view.render_once()
    assert view.run_buffer("lost").status == "lost" and view.node("/run/lost") is not None
    # the saturation events are listed, not marked in the scene
    events = view.run_buffer("lost").snapshot()[1]
    sat = [i for i, e in enumerate(events) if e["kind"].startswith("saturation")]
    assert sat and all(view.node(f"/run/events/{i}") is None for i in sat)
    assert "thrust command on its bound (1.5 N)" in view.gui_events.content
