"""Charts: the estimator charts the dashboard draws from a run's telemetry (quadftc.api.charts)."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter

from quadftc.api.charts import CHARTS, chart_json

router = APIRouter(prefix="/charts", tags=["charts"])


@router.get("")
def list_charts() -> list[dict[str, Any]]:
    """Every chart: key, title, lines (column, label, colour, dashed, scale), outer_only (outer-step
    rows only), cumulative (columns shown as running sums), dashboard (its place there, or null)."""
    return [chart_json(chart) for chart in CHARTS]
