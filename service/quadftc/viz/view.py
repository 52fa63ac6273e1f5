"""FlightView: the one owner of the viser server, the 3D scene and its GUI, and the registry of the
runs it shows (their buffers, the selection). Its GUI is quadftc.viz.controls, its drawing thread
quadftc.viz.drawing, its replay quadftc.viz.replay.

Threads and hand-over:
- The service's run threads call the hooks `on_run_started`, `on_row`, `on_event` and
  `on_run_ended`. They only store into per-run buffers under a short lock and never wait on the
  network or the scene (on_row is a lock, a dict lookup and a row copy: a few microseconds).
- The view's own thread draws at `fps` (default 25 Hz): each frame takes the latest rows of the
  displayed run and applies everything in one `with server.atomic():`. It is the only writer of
  scene nodes and of the GUI's outputs; GUI callbacks only record a request or call the service.
- GUI actions (start a preset, inject a fault, pick a run, replay) call the `actions` object
  (quadftc.viz.actions.ViewerActions) from viser's callback threads.
"""

from __future__ import annotations

import contextlib
import io
import threading
import time
from collections import OrderedDict
from typing import TYPE_CHECKING, Self

import numpy as np
import viser

from quadftc.params import INNER_PERIOD_S, QuadrotorParams
from quadftc.sim.core import RunStatus
from quadftc.types import FloatArray
from quadftc.viz.actions import ViewerActions
from quadftc.viz.buffer import RunBuffer
from quadftc.viz.controls import Controls
from quadftc.viz.drawing import Drawing
from quadftc.viz.replay import Replay
from quadftc.viz.scene import LostMark, Markers, QuadBody, Trail, add_world

if TYPE_CHECKING:  # the view runs without the API loaded (e.g. a replay on its own)
    from quadftc.api.runs import RunInfo


def reference_path_of(spec: dict, n: int = 600) -> FloatArray | None:
    """The desired path of a scenario spec sampled at n points over its duration, (n, 3) [m]."""
    from quadftc.sim.binding import make_reference
    from quadftc.sim.scenario import ScenarioSpec

    try:
        s = ScenarioSpec.model_validate(spec)
    except ValueError:
        return None  # not a full spec (e.g. a run loaded for replay): the pd columns will do
    ts = np.linspace(0.0, s.duration_s, n)
    return make_reference(s.reference).eval_many(ts)[0]


class FlightView(Controls, Drawing, Replay):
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
        with _without_viser_banner():
            self.server = viser.ViserServer(host=host, port=port, label=label, verbose=False)
        self._lock = threading.Lock()  # guards _runs and the selection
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
            self.lost_mark = LostMark(scene)
        self._lost_notified: set[str] = set()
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
        self._follow_offset: dict[int, FloatArray] = {}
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

    @property
    def upstream(self) -> str | None:
        """Where the service reaches this view to serve it at /view/ through its own port: viser's own
        server, when it listens on loopback only (it checks neither Origin nor a token itself)."""
        return f"http://127.0.0.1:{self.port}" if self.host == "127.0.0.1" else None

    def on_run_started(
        self, run: RunInfo | str, spec_dict: dict | None = None, reference_path: FloatArray | None = None
    ) -> None:
        """A run starts: keep its spec and desired path (n, 3) [m]; show it if 'show newest run' is on.

        Called either as on_run_started(run_id, spec_dict, reference_path) or with the service's
        run record (an object with id, spec (ScenarioSpec) and n_steps, e.g. quadftc.api.runs.RunInfo);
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
        if n_steps is None and spec.get("duration_s"):  # a guess from the paper's inner period Δ
            n_steps = round(float(spec["duration_s"]) / INNER_PERIOD_S)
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

    def on_row(self, run_id: str, row: FloatArray) -> None:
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

    def on_run_ended(
        self, run_id: str, status: str, outcome: str | None = None, outcome_reason: str | None = None
    ) -> None:
        """A run ended with `status` and its verdict (metrics outcome and outcome_reason)."""
        buf = self._runs.get(run_id)
        if buf is None:
            buf = self._adopt(str(run_id))
        buf.set_verdict(outcome, outcome_reason)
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
        status, spec, verdict = RunStatus.finished.value, {}, (None, None)
        for info in self._list_runs():
            if info["id"] == run_id:
                status = info.get("status", status)
                spec = {"name": info.get("scenario", "")}
                verdict = (info.get("outcome"), info.get("outcome_reason"))
        rows = np.asarray(self.actions.telemetry(run_id), dtype=float)
        events_fn = getattr(self.actions, "events", None)
        events = list(events_fn(run_id)) if callable(events_fn) else []
        buf = RunBuffer.from_telemetry(run_id, rows, status=status, spec=spec, events=events)
        buf.set_verdict(*verdict)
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
        with _without_viser_banner():
            self.server.stop()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


@contextlib.contextmanager
def _without_viser_banner():
    """viser prints its own server's address at start and "Server stopped" at the end, whatever
    `verbose` says; that address is a private loopback port users must not open (they open /view/
    on the service's port), so what it prints while starting or stopping is dropped."""
    with contextlib.redirect_stdout(io.StringIO()):
        yield
