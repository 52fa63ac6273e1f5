"""The estimator panel's charts (defined in quadftc.api.charts): their data (pure numpy) and uPlot options.

Each chart is one viser uPlot; its data is rebuilt from the displayed rows at the plot rate,
decimated to at most MAX_POINTS samples so that a long realtime run costs the same as a short one.
"""

from __future__ import annotations

import numpy as np

from quadftc.api.charts import CHARTS, Chart, Line
from quadftc.sim.telemetry import INDEX
from quadftc.types import FloatArray
from quadftc.viz.geometry import decimate_index

MAX_POINTS = 400  # a chart in the GUI panel is ~250 px wide

__all__ = ["CHARTS", "MAX_POINTS", "Chart", "Line", "chart_data", "uplot_axes", "uplot_scales", "uplot_series"]


def _fill_nan(y: FloatArray) -> FloatArray:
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


def chart_data(
    chart: Chart, rows: FloatArray, max_points: int = MAX_POINTS, sums: dict[str, FloatArray] | None = None
) -> tuple[FloatArray, ...]:
    """(t, y_1, ..., y_m) for one chart from telemetry rows (n, C); empty arrays if no rows. `sums`:
    the running sums of cumulative columns at each row, when the rows are a decimated record."""
    sums = dict(sums or {})
    if chart.outer_only and len(rows):
        outer = rows[:, INDEX["outer"]] > 0.5
        rows = rows[outer]
        sums = {c: s[outer] for c, s in sums.items()}
    if len(rows) == 0:
        return tuple(np.zeros(0) for _ in range(len(chart.lines) + 1))
    cols = {}
    for line in chart.lines:
        y = rows[:, INDEX[line.column]]
        if line.column in chart.cumulative:
            y = sums[line.column] if line.column in sums else np.cumsum(np.nan_to_num(y))
        cols[line.column] = y
    idx = decimate_index(len(rows), max_points)
    t = rows[idx, INDEX["t"]]
    return (t, *(_fill_nan(cols[line.column][idx].astype(float)) for line in chart.lines))


def uplot_series(chart: Chart) -> tuple[dict, ...]:
    series: list[dict[str, object]] = [{"label": "t [s]"}]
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
    axes: list[dict[str, object]] = [{}]
    for i, key in enumerate(scales):
        axes.append({"scale": key, "side": 3 if i == 0 else 1, "grid": {"show": i == 0}})
    return tuple(axes)
