"""What the parts of the 3D view (quadftc.viz.controls, drawing, replay and the view itself) share:
the viser server, the scene objects, the GUI handles, the run registry and the drawing state.
FlightView.__init__ sets all of it; each part is a base class of FlightView that reads and writes
it, and the methods one part calls on another are declared here."""

from __future__ import annotations

import threading
from collections import OrderedDict
from typing import Any

import viser

from quadftc.types import FloatArray
from quadftc.viz.actions import ViewerActions
from quadftc.viz.buffer import RunBuffer
from quadftc.viz.scene import LostMark, Markers, QuadBody, Trail


class ViewState:
    server: viser.ViserServer
    fps: float
    plot_hz: float
    _actions: ViewerActions | None
    # the scene
    quad: QuadBody
    trail: Trail
    markers: Markers
    lost_mark: LostMark
    _lost_notified: set[str]  # runs whose loss the watchers were told of
    reference: Any  # the desired path's scene node, once drawn
    # the runs held and the selection (under _lock)
    _lock: threading.Lock
    _runs: OrderedDict[str, RunBuffer]
    _selected: str | None
    _select_gen: int
    _runs_dirty: bool
    _remote_runs: list[str]
    _presets: list[str]
    _errors: dict[str, int]
    _stats: dict[str, float]
    _stop: threading.Event
    # drawing-thread state
    _drawn_gen: int
    _drawn_n: int
    _drawn_stride: int
    _drawn_version: int
    _drawn_status: str
    _replay_t: float | None
    _last_plot: float
    _plotted_n: int
    _last_text: float
    _follow_offset: dict[int, FloatArray]
    _seen_n: int
    _seen_at: float
    _last_poll: float
    # the GUI's handles (viser's handle types)
    gui_run: Any
    gui_newest: Any
    gui_refresh: Any
    gui_status: Any
    gui_preset: Any
    gui_mode: Any
    gui_speed_start: Any
    gui_start: Any
    gui_rotor: Any
    gui_eff: Any
    gui_eff_hint: Any
    gui_next_fault: Any
    gui_loss: Any
    gui_bias: Any
    gui_bias_btn: Any
    gui_gust: Any
    gui_gust_s: Any
    gui_gust_btn: Any
    gui_clear: Any
    gui_pause: Any
    gui_follow: Any
    gui_magnify: Any
    gui_legend: Any
    gui_replay: Any
    gui_play: Any
    gui_speed: Any
    gui_live: Any
    gui_events: Any
    gui_plots: dict[str, Any]
    _action_buttons: list[Any]

    @property
    def actions(self) -> ViewerActions | None:
        return self._actions

    # -- what one part calls on another (defined by the view, the controls and the replay) ------
    def select(self, run_id: str) -> None:
        raise NotImplementedError

    def _list_runs(self) -> list[dict]:
        raise NotImplementedError

    def _count_error(self, where: str, exc: BaseException) -> None:
        raise NotImplementedError

    def _replay_index(self, rows: FloatArray, t: float) -> int:
        raise NotImplementedError

    def _update_replay_controls(self, buf: RunBuffer, rows: FloatArray, finished: bool) -> None:
        raise NotImplementedError

    def _on_replay_slider(self, event) -> None:
        raise NotImplementedError

    def _on_play(self, event) -> None:
        raise NotImplementedError

    def _back_to_live(self) -> None:
        raise NotImplementedError
