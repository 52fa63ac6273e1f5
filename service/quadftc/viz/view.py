"""FlightView: the one owner of the viser server, the 3D scene and its GUI.

Threads and hand-over:
- The service's run threads call the hooks `on_run_started`, `on_row`, `on_event` and
  `on_run_ended`. They only store into per-run buffers under a short lock and never wait on the
  network or the scene (on_row is a lock, a dict lookup and a row copy: a few microseconds).
- The view's own thread draws at `fps` (default 25 Hz): each frame takes the latest rows of the
  displayed run and applies everything in one `with server.atomic():`. It is the only writer of
  scene nodes and of the GUI's outputs; GUI callbacks only record a request or call the service.
- GUI actions (start a preset, inject a fault, pick a run, replay) call the `actions` object
  (service.viz.actions.ViewerActions) from viser's callback threads.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import OrderedDict
from typing import Self

import numpy as np
import viser

from quadftc.params import FLIGHT_S, INNER_PERIOD_S, QuadrotorParams
from quadftc.sim.core import RunStatus
from quadftc.sim.telemetry import INDEX, span
from quadftc.store.sqlite import LIVE_STATUSES
from quadftc.viz import plots
from quadftc.viz.actions import ViewerActions
from quadftc.viz.buffer import RunBuffer
from quadftc.viz.events import actuator_state, describe
from quadftc.viz.geometry import euler_zyx_to_wxyz
from quadftc.viz.scene import THRUST_M_PER_N, Markers, QuadBody, Trail, add_reference, add_world


def reference_path_of(spec: dict, n: int = 600) -> np.ndarray | None:
    """The desired path of a scenario spec sampled at n points over its duration, (n, 3) [m]."""
    from quadftc.sim.binding import make_reference
    from quadftc.sim.scenario import ScenarioSpec

    try:
        s = ScenarioSpec.model_validate(spec)
    except ValueError:
        return None  # not a full spec (e.g. a run loaded for replay): the pd columns will do
    ts = np.linspace(0.0, s.duration_s, n)
    return make_reference(s.reference).eval_many(ts)[0]


log = logging.getLogger(__name__)

_P, _Q, _ROTOR = span("p"), span("q"), span("rotor", 4)
_K, _T = INDEX["k"], INDEX["t"]
NO_RUN = "(no run)"
INNER_DT_S = INNER_PERIOD_S  # Δ of the paper (Section 6): only to size buffers and guess n_steps from a duration
FOLLOW_DISTANCE_M = 10.0
STALL_S = 2.0  # rows stalled this long: ask the service whether the run ended
LEGEND = (
    "**Rotor colours**: green healthy · amber→red loss of effectiveness (red ≥ 50 %) · "
    "purple +bias · blue −bias. Hub amber: wrench-level fault (σT, στ). "
    f"Teal arrows: commanded rotor thrust ({THRUST_M_PER_N:g} m per N × body size)."
)


class FlightView:
    """The live 3D view of quadftc runs (viser). See the module docstring for the threading.

    host, port:  where viser serves (port 0: any free port; `url` tells which).
    actions:     the service's ViewerActions, or None (view only: no start/inject/replay loading).
    fps:         display rate [Hz] of the scene (the plots refresh at plot_hz).
    start:       start the drawing thread now (tests pass False and call render_once()).
    """

    def __init__(
        self,
        host: str = "127.0.0.1",
        port: int = 8080,
        actions: ViewerActions | None = None,
        fps: float = 25.0,
        plot_hz: float = 2.0,
        presets: list[str] | None = None,
        params: QuadrotorParams | None = None,
        magnify: float = 3.0,
        max_runs: int = 8,
        start: bool = True,
        label: str = "quadftc",
    ):
        if not 1.0 <= fps <= 60.0:
            raise ValueError(f"fps must lie in [1, 60] Hz, got {fps}")
        self._actions = actions
        self.fps, self.plot_hz, self.max_runs = float(fps), float(plot_hz), int(max_runs)
        self.host = host
        self.server = viser.ViserServer(host=host, port=port, label=label, verbose=False)
        self._lock = threading.Lock()  # guards _runs, _order and the selection
        self._runs: OrderedDict[str, RunBuffer] = OrderedDict()
        self._selected: str | None = None
        self._select_gen = 0  # bumped on every selection: the drawing thread resets the run's nodes
        self._runs_dirty = True
        self._errors: dict[str, int] = {}
        self._stats = {"frames": 0, "frame_s_total": 0.0, "frame_s_max": 0.0, "started": time.perf_counter()}
        if presets is None:
            from quadftc.sim.presets import PRESETS

            presets = list(PRESETS)
        self._presets = list(presets) or ["paper-fault"]
        self._remote_runs: list[str] = []  # run ids the service listed (Refresh run list)

        scene = self.server.scene
        self.server.initial_camera.position = (24.0, -26.0, 22.0)
        self.server.initial_camera.look_at = (0.0, 0.0, 8.0)
        with self.server.atomic():
            add_world(scene)
            self.quad = QuadBody(scene, params or QuadrotorParams(), magnify=magnify)
            self.reference = None
            self.trail = Trail(scene, "/run/trail")
            self.markers = Markers(scene)
        self._build_gui(magnify)

        # drawing-thread state (touched only by render_once)
        self._drawn_gen = -1
        self._drawn_n = 0
        self._drawn_stride = 1
        self._drawn_version = -1
        self._drawn_status = ""
        self._replay_t: float | None = None  # None: live (show the latest row)
        self._last_plot = 0.0
        self._plotted_n = -1  # rows the charts show
        self._last_text = 0.0
        self._follow_offset: dict[int, np.ndarray] = {}
        self._seen_n, self._seen_at, self._last_poll = 0, 0.0, 0.0

        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        if start:
            self.start()

    def start(self) -> None:
        """Start the drawing thread (idempotent; the service's lifespan may call it)."""
        if self._thread is None:
            self._thread = threading.Thread(target=self._loop, name="quadftc-view", daemon=True)
            self._thread.start()

    def stop(self) -> None:
        """Stop drawing and the viser server (the service's lifespan calls it at shutdown)."""
        self.close()

    @property
    def actions(self) -> ViewerActions | None:
        return self._actions

    @actions.setter
    def actions(self, actions: ViewerActions | None) -> None:
        """Plug in (or remove) the service's actions; the GUI's action buttons follow."""
        self._actions = actions
        read_only = actions is None or bool(getattr(actions, "read_only", False))
        for button in self._action_buttons:
            button.disabled = read_only

    # ------------------------------------------------------------------ service hooks (any thread)
    @property
    def port(self) -> int:
        return self.server.get_port()

    @property
    def url(self) -> str:
        host = "127.0.0.1" if self.host in ("0.0.0.0", "") else self.host
        return f"http://{host}:{self.port}/"

    def on_run_started(self, run, spec_dict: dict | None = None, reference_path: np.ndarray | None = None) -> None:
        """A run starts: keep its spec and desired path (n, 3) [m]; show it if 'show newest run' is on.

        Called either as on_run_started(run_id, spec_dict, reference_path) or with the service's
        run record (an object with id, spec (ScenarioSpec) and n_steps, e.g. service.api.runs.RunInfo);
        a missing reference path is sampled from the spec's reference."""
        n_steps = None
        if hasattr(run, "id") and hasattr(run, "spec"):
            run_id, spec = str(run.id), run.spec
            spec_dict = spec.model_dump(mode="json") if hasattr(spec, "model_dump") else dict(spec)
            n_steps = getattr(run, "n_steps", None)
        else:
            run_id = str(run)
        spec = dict(spec_dict or {})
        if reference_path is None and spec:
            reference_path = reference_path_of(spec)
        ref = None if reference_path is None else np.asarray(reference_path, dtype=float).reshape(-1, 3)
        if n_steps is None and spec.get("duration_s"):
            n_steps = round(float(spec["duration_s"]) / INNER_DT_S)
        with self._lock:
            buf = self._runs.get(run_id)
            if buf is None:
                self._runs[run_id] = RunBuffer(run_id, spec=spec, reference=ref, n_steps=n_steps)
            else:  # events (the scenario's scheduled faults) may have come first: keep them
                buf.spec, buf.reference, buf.n_steps = spec, ref, n_steps
                buf.set_status(RunStatus.running.value)
                if self._selected == run_id:
                    self._select_gen += 1  # redraw with the desired path
            self._runs.move_to_end(run_id)
            self._evict_locked()
            self._runs_dirty = True
            if self._follow_newest or self._selected is None:
                self._select_locked(run_id)

    def on_row(self, run_id: str, row: np.ndarray) -> None:
        """One telemetry row (COLUMNS order). Cheap: copies it into the run's buffer."""
        buf = self._runs.get(run_id)
        if buf is None:
            buf = self._adopt(str(run_id))
        buf.append(row)

    def on_event(self, run_id: str, event: dict) -> None:
        """A fault event {"kind", "k", "t", "params"} (scheduled or injected); duplicates are ignored."""
        buf = self._runs.get(run_id)
        if buf is None:
            buf = self._adopt(str(run_id))
        buf.add_event(event)

    def on_run_ended(self, run_id: str, status: str) -> None:
        buf = self._runs.get(run_id)
        if buf is None:
            buf = self._adopt(str(run_id))
        buf.set_status(RunStatus(status).value)
        with self._lock:
            self._runs_dirty = True

    def _adopt(self, run_id: str) -> RunBuffer:
        """A run seen first through on_row/on_event (its start was missed): track it anyway."""
        with self._lock:
            buf = self._runs.get(run_id)
            if buf is None:
                buf = self._runs[run_id] = RunBuffer(run_id)
                self._evict_locked()
                self._runs_dirty = True
                if self._selected is None:
                    self._select_locked(run_id)
            return buf

    def _evict_locked(self) -> None:
        while len(self._runs) > self.max_runs:
            victim = next(
                (r for r, b in self._runs.items() if b.status != RunStatus.running and r != self._selected), None
            )
            if victim is None:
                break
            del self._runs[victim]

    # ------------------------------------------------------------------ selection and queries
    def select(self, run_id: str) -> None:
        """Show `run_id` (loading its telemetry through actions.telemetry if not held here)."""
        run_id = str(run_id)
        if run_id not in self._runs:
            self._load(run_id)
        with self._lock:
            self._select_locked(run_id)

    def _select_locked(self, run_id: str) -> None:
        if run_id != self._selected:
            self._selected = run_id
            self._select_gen += 1

    def _load(self, run_id: str) -> None:
        if self.actions is None:
            raise KeyError(f"run {run_id!r} is not held by the view and no actions are plugged in")
        status, spec = RunStatus.finished.value, {}
        for info in self._list_runs():
            if info["id"] == run_id:
                status = info.get("status", status)
                spec = {"name": info.get("scenario", "")}
        rows = np.asarray(self.actions.telemetry(run_id), dtype=float)
        events_fn = getattr(self.actions, "events", None)
        events = list(events_fn(run_id)) if callable(events_fn) else []
        buf = RunBuffer.from_telemetry(run_id, rows, status=status, spec=spec, events=events)
        with self._lock:
            self._runs[run_id] = buf
            self._evict_locked()
            self._runs_dirty = True

    def _list_runs(self) -> list[dict]:
        if self.actions is None:
            return []
        out = []
        for info in self.actions.list_runs():
            out.append({"id": str(info)} if isinstance(info, str) else {**info, "id": str(info["id"])})
        return out

    @property
    def selected(self) -> str | None:
        return self._selected

    def run_buffer(self, run_id: str) -> RunBuffer | None:
        return self._runs.get(run_id)

    def node(self, name: str):
        """The scene node handle called `name` (e.g. '/quad/rotor_1'), for tests and tools."""
        return self.server.scene._handle_from_node_name.get(name)  # viser's own registry of node handles

    def stats(self) -> dict:
        s = self._stats
        frames = max(s["frames"], 1)
        elapsed = time.perf_counter() - s["started"]
        return {
            "frames": s["frames"],
            "display_hz": s["frames"] / elapsed if elapsed > 0 else 0.0,
            "frame_ms_mean": 1e3 * s["frame_s_total"] / frames,
            "frame_ms_max": 1e3 * s["frame_s_max"],
            "errors": dict(self._errors),
            "runs": list(self._runs),
            "selected": self._selected,
        }

    def close(self) -> None:
        if self._stop.is_set():
            return
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        self.server.stop()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ------------------------------------------------------------------ GUI
    @property
    def _follow_newest(self) -> bool:
        return bool(self.gui_newest.value)

    def _build_gui(self, magnify: float) -> None:
        gui = self.server.gui
        with gui.add_folder("Run"):
            self.gui_run = gui.add_dropdown("Run", [NO_RUN], initial_value=NO_RUN)
            self.gui_newest = gui.add_checkbox("Show newest run", True)
            self.gui_refresh = gui.add_button("Refresh run list")
            self.gui_status = gui.add_markdown("No run yet.")
        with gui.add_folder("Start"):
            self.gui_preset = gui.add_dropdown(
                "Preset",
                self._presets,
                initial_value="paper-fault" if "paper-fault" in self._presets else self._presets[0],
            )
            self.gui_mode = gui.add_dropdown("Mode", ["realtime", "lockstep"], initial_value="realtime")
            self.gui_speed_start = gui.add_number("Speed ×", 1.0, min=0.1, max=100.0, step=0.1)
            self.gui_start = gui.add_button("Start run", disabled=self.actions is None)
        with gui.add_folder("Inject fault"):
            self.gui_rotor = gui.add_dropdown("Rotor", ["1", "2", "3", "4"], initial_value="1")
            self.gui_eff = gui.add_number("Effectiveness", 0.6, min=0.0, max=1.0, step=0.05)
            self.gui_loss = gui.add_button("Inject rotor loss", disabled=self.actions is None)
            self.gui_bias = gui.add_number("Bias [N]", 1.0, min=-20.0, max=20.0, step=0.1)
            self.gui_bias_btn = gui.add_button("Inject rotor bias", disabled=self.actions is None)
            self.gui_gust = gui.add_vector3("Gust peak [N]", (2.0, 0.0, 0.0), step=0.1)
            self.gui_gust_s = gui.add_number("Gust duration [s]", 5.0, min=0.1, max=600.0, step=0.5)
            self.gui_gust_btn = gui.add_button("Inject gust", disabled=self.actions is None)
            self.gui_clear = gui.add_button("Clear faults", disabled=self.actions is None)
        with gui.add_folder("View"):
            self.gui_pause = gui.add_checkbox("Pause display", False)
            self.gui_follow = gui.add_checkbox("Follow camera", False)
            self.gui_magnify = gui.add_slider("Body size ×", 1.0, 10.0, 0.5, float(magnify))
            self.gui_legend = gui.add_markdown(LEGEND)
        with gui.add_folder("Replay"):
            self.gui_replay = gui.add_slider("Time [s]", 0.0, FLIGHT_S, INNER_PERIOD_S, 0.0, disabled=True)
            self.gui_play = gui.add_checkbox("Play", False, disabled=True)
            self.gui_speed = gui.add_dropdown("Speed", ["0.5", "1", "2", "5"], initial_value="1")
            self.gui_live = gui.add_button("Back to live / end")
        with gui.add_folder("Events"):
            self.gui_events = gui.add_markdown("No events.")
        with gui.add_folder("Estimator", expand_by_default=True):
            self.gui_plots = {}
            for chart in plots.CHARTS:
                data = plots.chart_data(chart, np.zeros((0, len(INDEX))))
                self.gui_plots[chart.key] = gui.add_uplot(
                    data,
                    plots.uplot_series(chart),
                    title=chart.title,
                    axes=plots.uplot_axes(chart),
                    scales=plots.uplot_scales(chart),
                    aspect=1.6,
                    cursor={"show": True},
                    legend={"show": True},
                )

        self._action_buttons = [self.gui_start, self.gui_loss, self.gui_bias_btn, self.gui_gust_btn, self.gui_clear]
        self.gui_run.on_update(self._on_pick_run)
        self.gui_refresh.on_click(lambda ev: self._guarded(ev, self._refresh_runs))
        self.gui_start.on_click(lambda ev: self._guarded(ev, self._start))
        self.gui_loss.on_click(
            lambda ev: self._guarded(
                ev,
                lambda: self._inject(
                    {
                        "kind": "rotor_loe",
                        "rotor": int(self.gui_rotor.value),
                        "effectiveness": float(self.gui_eff.value),
                    }
                ),
            )
        )
        self.gui_bias_btn.on_click(
            lambda ev: self._guarded(
                ev,
                lambda: self._inject(
                    {"kind": "rotor_bias", "rotor": int(self.gui_rotor.value), "bias_n": float(self.gui_bias.value)}
                ),
            )
        )
        self.gui_gust_btn.on_click(
            lambda ev: self._guarded(
                ev,
                lambda: self._inject(
                    {
                        "kind": "gust",
                        "peak_n": [float(x) for x in self.gui_gust.value],
                        "duration_s": float(self.gui_gust_s.value),
                    }
                ),
            )
        )
        self.gui_clear.on_click(lambda ev: self._guarded(ev, lambda: self._inject({"kind": "clear"})))
        self.gui_replay.on_update(self._on_replay_slider)
        self.gui_play.on_update(self._on_play)
        self.gui_live.on_click(lambda ev: self._back_to_live())

    def _guarded(self, event, action) -> None:
        """Run a GUI action; show its failure to the user who clicked (and count it)."""
        try:
            message = action()
            if message and event.client is not None:
                event.client.add_notification("quadftc", message, auto_close_seconds=4.0)
        except Exception as exc:
            self._count_error("gui", exc)
            if event.client is not None:
                event.client.add_notification("quadftc: action failed", str(exc), color="red", auto_close_seconds=8.0)

    def _start(self) -> str:
        if self.actions is None:
            raise RuntimeError("no service actions plugged in")
        run_id = self.actions.start_run(
            str(self.gui_preset.value), mode=str(self.gui_mode.value), speed=float(self.gui_speed_start.value)
        )
        if not self._follow_newest:
            self.select(str(run_id))
        return f"started {self.gui_preset.value} as run {run_id}"

    def _inject(self, fault: dict) -> str:
        if self.actions is None:
            raise RuntimeError("no service actions plugged in")
        run_id = self._selected
        buf = self._runs.get(run_id) if run_id else None
        if buf is None or buf.status != RunStatus.running:
            raise RuntimeError("pick a running run first")
        fault = {**fault, "at_s": None}
        event = self.actions.inject_fault(run_id, fault)
        if isinstance(event, dict) and "k" in event:
            buf.add_event(event)  # the service also calls on_event; duplicates are ignored
        return f"{fault['kind']} injected into run {run_id}"

    def _refresh_runs(self) -> None:
        known = self._list_runs()
        with self._lock:
            for info in known:
                if info["id"] in self._runs and info.get("status"):
                    self._runs[info["id"]].status = str(info["status"])
            self._remote_runs = [i["id"] for i in known]
            self._runs_dirty = True

    def _on_pick_run(self, event) -> None:
        if event.client is None or self.gui_run.value == NO_RUN:
            return  # our own assignment from the drawing thread
        value = str(self.gui_run.value)
        self._guarded(event, lambda: self.select(value))

    def _on_replay_slider(self, event) -> None:
        if event.client is not None:
            self._replay_t = float(self.gui_replay.value)

    def _on_play(self, event) -> None:
        if event.client is not None and self.gui_play.value and self._replay_t is None:
            self._replay_t = 0.0

    def _back_to_live(self) -> None:
        self._replay_t = None
        self.gui_play.value = False

    def _count_error(self, where: str, exc: BaseException) -> None:
        key = f"{where}: {type(exc).__name__}: {exc}"
        first = key not in self._errors
        self._errors[key] = self._errors.get(key, 0) + 1
        if first:
            log.exception("quadftc view %s failed", where, exc_info=exc)

    # ------------------------------------------------------------------ drawing thread
    def _loop(self) -> None:
        period = 1.0 / self.fps
        next_t = time.perf_counter()
        while not self._stop.is_set():
            self.render_once()
            next_t += period
            delay = next_t - time.perf_counter()
            if delay < -period:  # more than a frame behind (a heavy frame): restart the schedule, no burst
                next_t, delay = time.perf_counter(), 0.0
            self._stop.wait(max(delay, 0.0))  # a late wake-up is absorbed by the next, shorter wait

    def render_once(self) -> None:
        """Draw one frame: everything that changed since the last one, in one atomic batch."""
        t0 = time.perf_counter()
        try:
            with self.server.atomic():
                self._frame(t0)
        except Exception as exc:
            self._count_error("frame", exc)
        dt = time.perf_counter() - t0
        s = self._stats
        s["frames"] += 1
        s["frame_s_total"] += dt
        s["frame_s_max"] = max(s["frame_s_max"], dt)

    def _frame(self, now: float) -> None:
        with self._lock:
            run_id, gen = self._selected, self._select_gen
            buf = self._runs.get(run_id) if run_id else None
            runs_dirty, self._runs_dirty = self._runs_dirty, False
            run_ids = list(self._runs)
        if runs_dirty:
            self._update_run_list(run_ids, run_id)
        self.quad.set_magnify(float(self.gui_magnify.value))
        if gen != self._drawn_gen:
            self._reset_run(buf)
            self._drawn_gen = gen
        if buf is None:
            return
        rows, events, status, version = buf.snapshot()
        if status == RunStatus.running:
            status = self._infer_status(buf, rows, events, now)
        finished = status != RunStatus.running
        self._update_replay_controls(buf, rows, finished)
        if self.gui_pause.value and self._replay_t is None:
            return
        target = len(rows) if self._replay_t is None else self._replay_index(rows, self._replay_t)
        if target < self._drawn_n or buf.stride != self._drawn_stride:  # replayed back, or laid out anew
            self._drawn_stride = buf.stride
            self.trail.clear()
            self._drawn_n = 0
        if self.reference is None and len(rows) >= 2:
            self.reference = add_reference(self.server.scene, buf.reference_path())
        if target > self._drawn_n:
            self.trail.extend(rows[self._drawn_n : target, _P])
            self._drawn_n = target
        if target == 0:
            return
        row = rows[target - 1]
        if self._replay_t is None:  # live: the newest row, which a long run's buffer may not keep
            row = buf.latest()
        k_now = int(row[_K])
        self.quad.set_pose(row[_P], euler_zyx_to_wxyz(row[_Q]))
        self.quad.set_thrust(row[_ROTOR])
        self.quad.set_health(actuator_state(events, k_now))
        self._place_markers(rows, target, events, k_now)
        self._follow(row[_P])
        if version != self._drawn_version or status != self._drawn_status or now - self._last_text > 0.2:
            self._update_text(buf, row, events, status, k_now)
            self._drawn_version, self._drawn_status, self._last_text = version, status, now
        if target != self._plotted_n and now - self._last_plot >= 1.0 / self.plot_hz:
            for chart in plots.CHARTS:  # whole charts are re-sent: only when rows were added (or replayed)
                self.gui_plots[chart.key].data = plots.chart_data(chart, rows[:target])
            self._last_plot, self._plotted_n = now, target

    def _infer_status(self, buf: RunBuffer, rows: np.ndarray, events: list[dict], now: float) -> str:
        """A run's end when the service does not call on_run_ended: a run_failed event, all n_steps
        rows in, or (rows stalled for STALL_S) the status the service lists."""
        status = RunStatus.running.value
        if any(e.get("kind") == "run_failed" for e in events):
            status = RunStatus.failed.value
        elif buf.n_steps and buf.seen >= buf.n_steps:
            status = RunStatus.finished.value
        else:
            if buf.seen != self._seen_n:
                self._seen_n, self._seen_at = buf.seen, now
            elif self.actions is not None and now - self._seen_at > STALL_S and now - self._last_poll > STALL_S:
                self._last_poll = now
                for info in self._list_runs():
                    if info["id"] == buf.run_id and info.get("status") not in (None, *LIVE_STATUSES):
                        status = str(info["status"])
        if status != RunStatus.running:
            buf.set_status(status)
            self._runs_dirty = True
        return status

    def _reset_run(self, buf: RunBuffer | None) -> None:
        self.trail.clear()
        self.markers.clear()
        if self.reference is not None:
            self.reference.remove()
            self.reference = None
        self._drawn_n, self._drawn_version, self._drawn_status = 0, -1, ""
        self._replay_t = None
        self.gui_play.value = False
        self._last_plot, self._plotted_n = 0.0, -1
        self._seen_n, self._seen_at = 0, time.perf_counter()
        if buf is not None and buf.reference is not None and len(buf.reference) >= 2:
            self.reference = add_reference(self.server.scene, buf.reference)
        self._runs_dirty = True

    def _update_run_list(self, run_ids: list[str], selected: str | None) -> None:
        remote = self._remote_runs
        options = list(dict.fromkeys([*remote, *run_ids])) or [NO_RUN]
        options.reverse()  # newest first
        self.gui_run.options = options
        if selected is not None and selected in options:
            self.gui_run.value = selected

    def _replay_index(self, rows: np.ndarray, t: float) -> int:
        return int(np.searchsorted(rows[:, _T], t, side="right"))

    def _update_replay_controls(self, buf: RunBuffer, rows: np.ndarray, finished: bool) -> None:
        self.gui_replay.disabled = not finished
        self.gui_play.disabled = not finished
        if not finished or len(rows) == 0:
            if self._replay_t is not None and not finished:
                self._replay_t = None
            if len(rows):  # live: the (disabled) slider shows where the run is, at 0.5 s resolution
                t = float(rows[-1, _T])
                top = max(buf.duration_s or t, t, 0.02)
                if self.gui_replay.max != top:
                    self.gui_replay.max = top
                if abs(self.gui_replay.value - t) >= 0.5:
                    self.gui_replay.value = round(t, 2)
            return
        t_end = float(rows[-1, _T])
        if self.gui_replay.max != t_end:
            self.gui_replay.max = max(t_end, 0.02)
        if self._replay_t is not None and self.gui_play.value:
            self._replay_t = min(self._replay_t + float(self.gui_speed.value) / self.fps, t_end)
            if self._replay_t >= t_end:
                self.gui_play.value = False
        shown = t_end if self._replay_t is None else self._replay_t
        self.gui_replay.value = round(min(shown, t_end), 2)

    def _place_markers(self, rows: np.ndarray, target: int, events: list[dict], k_now: int) -> None:
        ks = rows[:target, _K]
        for i, event in enumerate(events):
            if i in self.markers.handles:
                continue
            k = int(event.get("k", -1))
            idx = int(np.searchsorted(ks, k))
            if idx < target and k >= ks[0]:  # the row of the step at which it took effect (or the next kept)
                self.markers.place(i, event, rows[idx, _P])
        self.markers.set_visible_until(events, k_now)

    def _follow(self, p: np.ndarray) -> None:
        if not self.gui_follow.value:
            self._follow_offset.clear()
            return
        for cid, client in self.server.get_clients().items():
            cam = client.camera
            offset = self._follow_offset.get(cid)
            if offset is None:  # keep the user's viewing direction, from FOLLOW_DISTANCE_M away
                offset = np.asarray(cam.position, float) - np.asarray(cam.look_at, float)
                norm = float(np.linalg.norm(offset))
                offset = offset / norm * FOLLOW_DISTANCE_M if norm > 1e-6 else np.array([6.0, -8.0, 5.0])
                self._follow_offset[cid] = offset
            with client.atomic():  # position first: viser shifts look_at along with a new position
                cam.position = p + offset
                cam.look_at = p

    def _update_text(self, buf: RunBuffer, row: np.ndarray, events: list[dict], status: str, k_now: int) -> None:
        name = buf.spec.get("name", "")
        mode = "live" if self._replay_t is None else "replay"
        lines = [
            f"**{buf.run_id}** {name} · **{status}** · {mode}",
            f"t = {row[_T]:.2f} s · err = {row[INDEX['err']]:.3f} m · rows {buf.seen}",
            "rotor cmd [N]: " + " ".join(f"{x:.2f}" for x in row[_ROTOR]),
        ]
        self.gui_status.content = "  \n".join(lines)
        if not events:
            self.gui_events.content = "No events."
            return
        table = ["| # | t [s] | kind | what | |", "|---|---|---|---|---|"]
        for i, e in enumerate(events):
            state = "applied" if int(e.get("k", 0)) <= k_now else "pending"
            table.append(f"| {i} | {float(e.get('t', 0)):.2f} | {e.get('kind')} | {describe(e)} | {state} |")
        self.gui_events.content = "\n".join(table)
