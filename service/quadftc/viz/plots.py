"""The estimator panel's charts: which telemetry columns each shows, and their data (pure numpy).

Each chart is one viser uPlot; its data is rebuilt from the displayed rows at the plot rate,
decimated to at most MAX_POINTS samples so that a long realtime run costs the same as a short one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadftc.sim.telemetry import INDEX
from quadftc.viz.geometry import decimate_index

MAX_POINTS = 400  # a chart in the GUI panel is ~250 px wide
_AXIS_COLOURS = {"x": "#d62728", "y": "#2ca02c", "z": "#1f77b4"}


@dataclass(frozen=True)
class Line:
    column: str
    label: str
    colour: str
    dashed: bool = False
    scale: str = "y"


@dataclass(frozen=True)
class Chart:
    key: str
    title: str
    lines: tuple[Line, ...]
    outer_only: bool = False  # sample only the outer-loop rows (MPC statistics)
    cumulative: tuple[str, ...] = ()  # columns shown as running sums (e.g. fallback count)


def _xyz(hat: str, true: str, hat_label: str, true_label: str) -> tuple[Line, ...]:
    lines = []
    for ax, colour in _AXIS_COLOURS.items():
        lines.append(Line(f"{hat}_{ax}", f"{hat_label} {ax}", colour))
        lines.append(Line(f"{true}_{ax}", f"{true_label} {ax}", colour, dashed=True))
    return tuple(lines)


CHARTS: tuple[Chart, ...] = (
    Chart(
        "sigma_p",
        "σ̂p vs true m/σT [kg]",
        (Line("sigma_p_hat", "σ̂p", "#e6550d"), Line("sigma_p_true", "m/σT", "#444444", dashed=True)),
    ),
    Chart("sigma_p0", "σ̂p0 vs true [m/s²]", _xyz("sigma_p0_hat", "sigma_p0_true", "σ̂p0", "true")),
    Chart("sigma_q", "σ̂q vs true [kg·m²]", _xyz("sigma_q_hat", "sigma_q_true", "σ̂q", "true")),
    Chart("sigma_q0", "σ̂q0 vs true [rad/s²]", _xyz("sigma_q0_hat", "sigma_q0_true", "σ̂q0", "true")),
    Chart("err", "tracking error ‖p − pd‖ [m]", (Line("err", "err", "#d62728"),)),
    Chart(
        "thrust",
        "thrust: commanded uT vs applied [N]",
        (Line("uT", "uT", "#1f77b4"), Line("thrust", "applied", "#444444", dashed=True)),
    ),
    Chart("torque", "torque: commanded uτ vs applied [N·m]", _xyz("u_tau", "torque", "uτ", "applied")),
    Chart(
        "mpc",
        "MPC solve time [ms] and fallbacks (count)",
        (
            Line("mpc_solve_ms", "solve ms", "#9467bd", scale="ms"),
            Line("mpc_fallback", "fallbacks", "#d62728", scale="n"),
        ),
        outer_only=True,
        cumulative=("mpc_fallback",),
    ),
)


def _fill_nan(y: np.ndarray) -> np.ndarray:
    """uPlot draws NaN as a broken scale: carry the last finite value forward (the first back)."""
    bad = ~np.isfinite(y)
    if not bad.any():
        return y
    if bad.all():
        return np.zeros_like(y)
    idx = np.where(~bad, np.arange(len(y)), 0)
    np.maximum.accumulate(idx, out=idx)
    y = y[idx]
    first = np.argmax(np.isfinite(y))
    y[:first] = y[first]
    return y


def chart_data(chart: Chart, rows: np.ndarray, max_points: int = MAX_POINTS) -> tuple[np.ndarray, ...]:
    """(t, y_1, ..., y_m) for one chart from telemetry rows (n, C); empty arrays if no rows."""
    if chart.outer_only and len(rows):
        rows = rows[rows[:, INDEX["outer"]] > 0.5]
    if len(rows) == 0:
        return tuple(np.zeros(0) for _ in range(len(chart.lines) + 1))
    cols = {}
    for line in chart.lines:
        y = rows[:, INDEX[line.column]]
        if line.column in chart.cumulative:
            y = np.cumsum(np.nan_to_num(y))
        cols[line.column] = y
    idx = decimate_index(len(rows), max_points)
    t = rows[idx, INDEX["t"]]
    return (t, *(_fill_nan(cols[line.column][idx].astype(float)) for line in chart.lines))


def uplot_series(chart: Chart) -> tuple[dict, ...]:
    series = [{"label": "t [s]"}]
    for line in chart.lines:
        s = {"label": line.label, "stroke": line.colour, "width": 1.5, "scale": line.scale}
        if line.dashed:
            s["dash"] = [6, 4]
        series.append(s)
    return tuple(series)


def uplot_scales(chart: Chart) -> dict:
    """x is simulated time in seconds (not a date); one auto-ranged y scale per line scale key."""
    scales = {"x": {"time": False}}
    for line in chart.lines:
        scales.setdefault(line.scale, {"auto": True})
    return scales


def uplot_axes(chart: Chart) -> tuple[dict, ...] | None:
    scales = list(dict.fromkeys(line.scale for line in chart.lines))
    if scales == ["y"]:
        return None
    axes = [{}]
    for i, key in enumerate(scales):
        axes.append({"scale": key, "side": 3 if i == 0 else 1, "grid": {"show": i == 0}})
    return tuple(axes)
