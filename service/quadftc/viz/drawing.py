"""The view's drawing thread: each frame takes the shown run's latest rows and applies everything
that changed in one `server.atomic()` batch. It is the only writer of scene nodes and of the GUI's
outputs."""

from __future__ import annotations

import time

import numpy as np

from quadftc.sim.core import LIVE_STATUSES, RunStatus
from quadftc.sim.telemetry import INDEX, span
from quadftc.types import FloatArray
from quadftc.viz import plots
from quadftc.viz.buffer import RunBuffer
from quadftc.viz.controls import NO_RUN
from quadftc.viz.events import actuator_state
from quadftc.viz.geometry import euler_zyx_to_wxyz
from quadftc.viz.scene import add_reference
from quadftc.viz.view_state import ViewState

_P, _Q, _ROTOR = span("p"), span("q"), span("rotor", 4)
_K, _T = INDEX["k"], INDEX["t"]
FOLLOW_DISTANCE_M = 10.0
# Events without a marker in the scene: saturation comes and goes (listed in the events table only).
UNMARKED = ("saturation_start", "saturation_end")
STALL_S = 2.0  # rows stalled this long: ask the service whether the run ended


class Drawing(ViewState):
    """FlightView's drawing thread (a mixin: the scene objects and the drawn state are the view's)."""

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
        self._draw_run(buf, now)

    def _draw_run(self, buf: RunBuffer, now: float) -> None:
        """Draw the shown run: trail, body, markers, camera, text and charts up to the shown row."""
        rows, sums, events, status, version = buf.snapshot_with_sums()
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
        self._show_lost(buf, status, row)
        self._follow(row[_P])
        if version != self._drawn_version or status != self._drawn_status or now - self._last_text > 0.2:
            self._update_text(buf, row, events, status, k_now)
            self._drawn_version, self._drawn_status, self._last_text = version, status, now
        if target != self._plotted_n and now - self._last_plot >= 1.0 / self.plot_hz:
            shown = {c: s[:target] for c, s in sums.items()}
            for chart in plots.CHARTS:  # whole charts are re-sent: only when rows were added (or replayed)
                self.gui_plots[chart.key].data = plots.chart_data(chart, rows[:target], sums=shown)
            self._last_plot, self._plotted_n = now, target

    def _infer_status(self, buf: RunBuffer, rows: FloatArray, events: list[dict], now: float) -> str:
        """A run's end when the service does not call on_run_ended: a run_failed event, all n_steps
        rows in, or (rows stalled for STALL_S) the status the service lists."""
        status = RunStatus.running.value
        if any(e.get("kind") == "run_lost" for e in events):
            status = RunStatus.lost.value
        elif any(e.get("kind") == "run_failed" for e in events):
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

    def _show_lost(self, buf: RunBuffer, status: str, row: FloatArray) -> None:
        """A lost run: a large red sphere and a label where the vehicle was lost (seen with the follow
        camera too), and a notification to everyone watching, once per run."""
        if status != RunStatus.lost or self._replay_t is not None:
            if self.lost_mark.shown:
                self.lost_mark.hide()
            return
        reason = buf.outcome_reason or buf.lost_reason() or "the vehicle was lost"
        if not self.lost_mark.shown:
            self.lost_mark.show(row[_P], reason)
        if buf.run_id not in self._lost_notified:
            self._lost_notified.add(buf.run_id)
            for client in self.server.get_clients().values():
                client.add_notification(f"Run {buf.run_id}: VEHICLE LOST", reason, color="red", with_close_button=True)

    def _reset_run(self, buf: RunBuffer | None) -> None:
        self.trail.clear()
        self.markers.clear()
        self.lost_mark.hide()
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

    def _place_markers(self, rows: FloatArray, target: int, events: list[dict], k_now: int) -> None:
        ks = rows[:target, _K]
        for i, event in enumerate(events):
            if i in self.markers.handles or event.get("kind") in UNMARKED:
                continue
            k = int(event.get("k", -1))
            idx = int(np.searchsorted(ks, k))
            if idx < target and k >= ks[0]:  # the row of the step at which it took effect (or the next kept)
                self.markers.place(i, event, rows[idx, _P])
        self.markers.set_visible_until(events, k_now)

    def _follow(self, p: FloatArray) -> None:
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

    def _update_text(self, buf: RunBuffer, row: FloatArray, events: list[dict], status: str, k_now: int) -> None:
        name = buf.spec.get("name", "")
        mode = "live" if self._replay_t is None else "replay"
        lines = [
            f"**{buf.run_id}** {name} · **{status}** · {mode}",
            f"t = {row[_T]:.2f} s · err = {row[INDEX['err']]:.3f} m · rows {buf.seen}",
            "rotor cmd [N]: " + " ".join(f"{x:.2f}" for x in row[_ROTOR]),
        ]
        if status == RunStatus.lost:
            lines.insert(0, f"### ⛔ VEHICLE LOST\n{buf.outcome_reason or buf.lost_reason() or ''}\n")
        elif buf.outcome:
            lines.append(f"verdict: **{buf.outcome.upper()}**: {buf.outcome_reason or ''}")
        self.gui_status.content = "  \n".join(lines)
        if not events:
            self.gui_events.content = "No events."
            return
        table = ["| # | t [s] | kind | what | |", "|---|---|---|---|---|"]
        for i, e in enumerate(events):
            state = "applied" if int(e.get("k", 0)) <= k_now else "pending"
            table.append(f"| {i} | {float(e.get('t', 0)):.2f} | {e.get('kind')} | {e['description']} | {state} |")
        self.gui_events.content = "\n".join(table)
