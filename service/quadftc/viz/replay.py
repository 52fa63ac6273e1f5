"""The view's replay of an ended run: the time slider, play at a chosen speed, back to live."""

from __future__ import annotations

import numpy as np

from quadftc.sim.telemetry import INDEX
from quadftc.types import FloatArray
from quadftc.viz.buffer import RunBuffer
from quadftc.viz.view_state import ViewState

_T = INDEX["t"]


class Replay(ViewState):
    """FlightView's replay controls (a mixin: the GUI handles and _replay_t are the view's own)."""

    def _on_replay_slider(self, event) -> None:
        if event.client is not None:
            self._replay_t = float(self.gui_replay.value)

    def _on_play(self, event) -> None:
        if event.client is not None and self.gui_play.value and self._replay_t is None:
            self._replay_t = 0.0

    def _back_to_live(self) -> None:
        self._replay_t = None
        self.gui_play.value = False

    def _replay_index(self, rows: FloatArray, t: float) -> int:
        return int(np.searchsorted(rows[:, _T], t, side="right"))

    def _update_replay_controls(self, buf: RunBuffer, rows: FloatArray, finished: bool) -> None:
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
