"""The view's GUI: its folders of controls, and the actions they call on the service (start a
preset, inject a fault, pick a run). Callbacks run in viser's threads: they only record a request
or call the service's actions; the drawing thread is the only writer of scene nodes."""

from __future__ import annotations

import logging
import math

import numpy as np

from quadftc.params import FLIGHT_S, INNER_PERIOD_S
from quadftc.sim.core import RunStatus
from quadftc.sim.telemetry import INDEX
from quadftc.viz import plots
from quadftc.viz.scene import THRUST_M_PER_N
from quadftc.viz.view_state import ViewState

log = logging.getLogger(__name__)

NO_RUN = "(no run)"
# The fault panel's default: a 3 % loss, inside what the paper's spiral tolerates (measured with
# the verdict of quadftc.sim.verdict at T-bar = 2 N; README "Lost runs end early").
DEFAULT_EFFECTIVENESS = 0.97
EFFECTIVENESS_HINT = (
    "Tolerated on the paper spiral (T̄ = 2 N), one rotor: down to 0.85 from 15 s on its own (0.80 is "
    "lost); down to 0.95 at 8 s in paper-fault (0.90 is lost)."
)
LEGEND = (
    "**Rotor colours**: green healthy · amber→red loss of effectiveness (red ≥ 50 %) · "
    "purple +bias · blue −bias. Hub amber: wrench-level fault (σT, στ). "
    f"Teal arrows: commanded rotor thrust ({THRUST_M_PER_N:g} m per N × body size)."
)


class Controls(ViewState):
    """FlightView's GUI (a mixin: the handles are attributes of the view, gui_*)."""

    @property
    def _follow_newest(self) -> bool:
        return bool(self.gui_newest.value)

    def _build_gui(self, magnify: float) -> None:
        gui = self.server.gui
        self._build_run_folder(gui)
        self._build_start_folder(gui)
        self._build_fault_folder(gui)
        self._build_view_folder(gui, magnify)
        self._build_replay_folder(gui)
        with gui.add_folder("Events"):
            self.gui_events = gui.add_markdown("No events.")
        self._build_charts(gui)
        self._action_buttons = [self.gui_start, self.gui_loss, self.gui_bias_btn, self.gui_gust_btn, self.gui_clear]
        self._wire_controls()

    def _build_run_folder(self, gui) -> None:
        with gui.add_folder("Run"):
            self.gui_run = gui.add_dropdown("Run", [NO_RUN], initial_value=NO_RUN)
            self.gui_newest = gui.add_checkbox("Show newest run", True)
            self.gui_refresh = gui.add_button("Refresh run list")
            self.gui_status = gui.add_markdown("No run yet.")

    def _build_start_folder(self, gui) -> None:
        with gui.add_folder("Start"):
            self.gui_preset = gui.add_dropdown(
                "Preset",
                self._presets,
                initial_value="paper-fault" if "paper-fault" in self._presets else self._presets[0],
            )
            self.gui_mode = gui.add_dropdown("Mode", ["realtime", "lockstep"], initial_value="realtime")
            self.gui_speed_start = gui.add_number("Speed ×", 1.0, min=0.1, max=100.0, step=0.1)
            self.gui_start = gui.add_button("Start run", disabled=self.actions is None)

    def _build_fault_folder(self, gui) -> None:
        with gui.add_folder("Inject fault"):
            self.gui_rotor = gui.add_dropdown("Rotor", ["1", "2", "3", "4"], initial_value="1")
            self.gui_eff = gui.add_number(
                "Effectiveness", DEFAULT_EFFECTIVENESS, min=0.01, max=1.0, step=0.01, hint=EFFECTIVENESS_HINT
            )
            self.gui_eff_hint = gui.add_markdown(EFFECTIVENESS_HINT)
            self.gui_loss = gui.add_button("Inject rotor loss", disabled=self.actions is None)
            self.gui_bias = gui.add_number("Bias [N]", 1.0, min=-20.0, max=20.0, step=0.1)
            self.gui_bias_btn = gui.add_button("Inject rotor bias", disabled=self.actions is None)
            self.gui_gust = gui.add_vector3("Gust peak [N]", (2.0, 0.0, 0.0), step=0.1)
            self.gui_gust_s = gui.add_number("Gust duration [s]", 5.0, min=0.1, max=600.0, step=0.5)
            self.gui_gust_btn = gui.add_button("Inject gust", disabled=self.actions is None)
            self.gui_clear = gui.add_button("Clear faults", disabled=self.actions is None)
            # what the buttons send: a field left empty keeps its last number (viser sends no
            # empty value), so the values themselves are shown, never a silent 0
            self.gui_next_fault = gui.add_markdown(self._next_fault_text())

    def _build_view_folder(self, gui, magnify: float) -> None:
        with gui.add_folder("View"):
            self.gui_pause = gui.add_checkbox("Pause display", False)
            self.gui_follow = gui.add_checkbox("Follow camera", False)
            self.gui_magnify = gui.add_slider("Body size ×", 1.0, 10.0, 0.5, float(magnify))
            self.gui_legend = gui.add_markdown(LEGEND)

    def _build_replay_folder(self, gui) -> None:
        with gui.add_folder("Replay"):
            self.gui_replay = gui.add_slider("Time [s]", 0.0, FLIGHT_S, INNER_PERIOD_S, 0.0, disabled=True)
            self.gui_play = gui.add_checkbox("Play", False, disabled=True)
            self.gui_speed = gui.add_dropdown("Speed", ["0.5", "1", "2", "5"], initial_value="1")
            self.gui_live = gui.add_button("Back to live / end")

    def _build_charts(self, gui) -> None:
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

    def _wire_controls(self) -> None:
        clicked = (
            (self.gui_refresh, self._refresh_runs),
            (self.gui_start, self._start),
            (self.gui_loss, lambda: self._inject(self._rotor_loss())),
            (self.gui_bias_btn, lambda: self._inject(self._rotor_bias())),
            (self.gui_gust_btn, lambda: self._inject(self._gust())),
            (self.gui_clear, lambda: self._inject({"kind": "clear"})),
        )
        for button, action in clicked:
            button.on_click(lambda ev, action=action: self._guarded(ev, action))
        for field in (self.gui_rotor, self.gui_eff, self.gui_bias, self.gui_gust, self.gui_gust_s):
            field.on_update(lambda _ev: self._show_next_fault())
        self.gui_run.on_update(self._on_pick_run)
        self.gui_replay.on_update(self._on_replay_slider)
        self.gui_play.on_update(self._on_play)
        self.gui_live.on_click(lambda ev: self._back_to_live())

    def _next_fault_text(self) -> str:
        problems = [f"**{name}: {why}**" for name, why in self._field_problems()]
        gust = ", ".join(f"{float(x):g}" for x in self.gui_gust.value)
        sent = (
            f"Sends: rotor {self.gui_rotor.value} at effectiveness {float(self.gui_eff.value):g} · "
            f"bias {float(self.gui_bias.value):+g} N · gust {gust} N over {float(self.gui_gust_s.value):g} s"
        )
        return "  \n".join([*problems, sent])

    def _show_next_fault(self) -> None:
        self.gui_next_fault.content = self._next_fault_text()

    def _field_problems(self) -> list[tuple[str, str]]:
        """The fault fields whose value cannot be sent (not finite, or outside its bounds)."""
        checks = (
            ("Effectiveness", float(self.gui_eff.value), 0.0, 1.0),
            ("Bias [N]", float(self.gui_bias.value), -20.0, 20.0),
            ("Gust duration [s]", float(self.gui_gust_s.value), 0.1, 600.0),
            *((f"Gust peak {axis} [N]", float(x), -math.inf, math.inf) for axis, x in zip("xyz", self.gui_gust.value)),
        )
        out = []
        for name, value, lo, hi in checks:
            if not math.isfinite(value):
                out.append((name, "not a finite number"))
            elif not lo <= value <= hi:
                out.append((name, f"must lie in [{lo:g}, {hi:g}]"))
        return out

    def _rotor_loss(self) -> dict:
        return {"kind": "rotor_loe", "rotor": int(self.gui_rotor.value), "effectiveness": float(self.gui_eff.value)}

    def _rotor_bias(self) -> dict:
        return {"kind": "rotor_bias", "rotor": int(self.gui_rotor.value), "bias_n": float(self.gui_bias.value)}

    def _gust(self) -> dict:
        peak = [float(x) for x in self.gui_gust.value]
        return {"kind": "gust", "peak_n": peak, "duration_s": float(self.gui_gust_s.value)}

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
        if run_id is None or buf is None or buf.status != RunStatus.running:
            raise RuntimeError("pick a running run first")
        problems = self._field_problems()
        if problems:
            raise ValueError("nothing injected: " + "; ".join(f"{name} {why}" for name, why in problems))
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

    def _count_error(self, where: str, exc: BaseException) -> None:
        key = f"{where}: {type(exc).__name__}: {exc}"
        first = key not in self._errors
        self._errors[key] = self._errors.get(key, 0) + 1
        if first:
            log.exception("quadftc view %s failed", where, exc_info=exc)
