"""The estimator charts, defined once for the web dashboard (GET /api/charts) and the 3D view's
panel: which telemetry columns each shows, with labels, colours and scales."""

from __future__ import annotations

from dataclasses import asdict, dataclass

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
    dashboard: int | None = None  # its place on the web dashboard (None: the 3D view's panel only)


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
        dashboard=1,
    ),
    Chart("sigma_p0", "σ̂p0 vs true [m/s²]", _xyz("sigma_p0_hat", "sigma_p0_true", "σ̂p0", "true"), dashboard=2),
    Chart("sigma_q", "σ̂q vs true [kg·m²]", _xyz("sigma_q_hat", "sigma_q_true", "σ̂q", "true")),
    Chart("sigma_q0", "σ̂q0 vs true [rad/s²]", _xyz("sigma_q0_hat", "sigma_q0_true", "σ̂q0", "true"), dashboard=3),
    Chart("err", "tracking error ‖p − pd‖ [m]", (Line("err", "err", "#d62728"),), dashboard=0),
    Chart(
        "thrust",
        "thrust: commanded uT vs applied [N]",
        (Line("uT", "uT", "#1f77b4"), Line("thrust", "applied", "#444444", dashed=True)),
        dashboard=4,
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


def chart_json(chart: Chart) -> dict:
    """A chart as the API serves it: its fields, lines as a list of objects."""
    return asdict(chart)
