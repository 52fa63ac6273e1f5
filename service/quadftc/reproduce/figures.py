"""The Fig. 5-11 analogues of Section 6 and the fault-tolerance envelope, drawn with matplotlib
(Agg backend, no display needed) from the flown telemetry. Every figure function builds a
matplotlib Figure; `print_ready` makes any figure fit for a page and `save` writes it as PNG,
SVG or PDF (the report at full size, the README at a small size).

Print size: a figure is taken to be printed across a two-column page's full text width
(PRINT_WIDTH_IN); at that width no text may be smaller than PRINT_MIN_PT, and every title is
wrapped to the width it has (the figure's for the overall title, its panel's for a panel title).
"""

from __future__ import annotations

import textwrap
from pathlib import Path
from typing import Any, cast

import matplotlib

matplotlib.use("Agg")  # headless: before pyplot is imported anywhere in this process

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure
from matplotlib.text import Text

from quadftc.control.config import ControllerConfig
from quadftc.reproduce.envelope import Sweep
from quadftc.reproduce.studies import AXIS, PAPER_CASES, far_start_name
from quadftc.sim.presets import PAPER_FAULT_S
from quadftc.sim.telemetry import INDEX, span
from quadftc.types import FloatArray

CASE_STYLE = {
    "paper-nominal": ("fault-free", "tab:blue"),
    "paper-fault": ("fault at 15 s, adaptive", "tab:orange"),
    "paper-fault-noadapt": ("fault at 15 s, no adaptation", "tab:green"),
}
# Fault-free on top: until 15 s the fault runs are the same flight, drawn underneath it.
CASE_Z = {"paper-nominal": 3, "paper-fault": 2, "paper-fault-noadapt": 1}
XYZ = ("x", "y", "z")
DEG = 180.0 / np.pi


class Tel:
    """Named columns of a telemetry table (quadftc/sim/telemetry.py COLUMNS)."""

    def __init__(self, data: FloatArray):
        self.data = data

    @property
    def t(self) -> FloatArray:
        return self.data[:, INDEX["t"]]

    def col(self, name: str) -> FloatArray:
        return self.data[:, INDEX[name]]

    def vec(self, name: str, n: int = 3) -> FloatArray:
        return self.data[:, span(name, n)]

    @property
    def err(self) -> FloatArray:
        return self.col("err")


PRINT_WIDTH_IN = 7.0  # a two-column journal page's full text width [in]
PRINT_MIN_PT = 6.0  # the smallest text at that width [pt]
# PDF text as TrueType (Type 42), which journals' checks accept (Type 3 fonts they often refuse)
matplotlib.rcParams["pdf.fonttype"] = 42
# No creation date in SVG or PDF, and SVG's element ids from a fixed salt: the same figure gives
# the same bytes
matplotlib.rcParams["svg.hashsalt"] = "quadftc"
_NO_DATE = {".svg": {"Date": None}, ".pdf": {"CreationDate": None}}


def min_font_pt(fig: Figure) -> float:
    """The smallest font size [pt] in `fig` that prints at PRINT_MIN_PT when the figure is scaled
    to PRINT_WIDTH_IN (a figure narrower than that is printed at its own size)."""
    return PRINT_MIN_PT * max(1.0, fig.get_figwidth() / PRINT_WIDTH_IN)


def print_ready(fig: Figure) -> Figure:
    """`fig` with every text at least min_font_pt and every title wrapped to its width."""
    floor = min_font_pt(fig)
    for ax in fig.axes:
        for axis in ("x", "y", "z"):
            labels = getattr(ax, f"get_{axis}ticklabels", None)
            if labels is not None and any(float(t.get_fontsize()) < floor for t in labels()):
                ax.tick_params(axis=cast(Any, axis), labelsize=floor)  # "z": a 3D panel's third axis
    for text in fig.findobj(Text):
        if text.get_text() and float(text.get_fontsize()) < floor:
            text.set_fontsize(floor)
    if fig.get_layout_engine() is None:
        fig.tight_layout()
    # lays the panels out, so the titles are measured against their real widths; no pixels are
    # drawn (savefig draws them), which made this a third of the reproduction's figure time
    fig.draw_without_rendering()
    _wrap_titles(fig)
    return fig


def _titles(fig: Figure) -> list[tuple[Text, float]]:
    """Every title, and every x-axis label, with the width it may take [px]: the figure's for the
    overall title, its panel's for a panel's title and x label."""
    out = []
    suptitle = getattr(fig, "_suptitle", None)  # matplotlib keeps the artist only under this name
    if suptitle is not None:
        out.append((suptitle, 0.98 * fig.bbox.width))
    for ax in fig.axes:
        for title in (ax.title, getattr(ax, "_left_title", None), getattr(ax, "_right_title", None), ax.xaxis.label):
            if title is not None and title.get_text():
                out.append((title, 1.05 * ax.bbox.width))
    return out


def _wrap_titles(fig: Figure) -> None:
    renderer = fig.canvas.get_renderer()  # type: ignore[attr-defined]
    wrapped = False
    for title, room in _titles(fig):
        original = title.get_text()
        width = max(len(line) for line in original.splitlines())
        while title.get_window_extent(renderer).width > room and width > 20:
            width = int(width * 0.9)
            lines = [textwrap.fill(line, width, break_long_words=False) for line in original.splitlines()]
            title.set_text("\n".join(lines))
            wrapped = True
    if wrapped:
        fig.draw_without_rendering()  # the layout again, around the wrapped titles


def save(fig: Figure, path: Path, dpi: int, palette: bool = False) -> Path:
    """Write `fig` in the format its file name ends with (.png, .svg, .pdf); `palette` (PNG only):
    256 adaptive colours (a third of the bytes, for the committed README figures; line plots have
    few colours, so nothing visible is lost)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not palette or path.suffix != ".png":
        fig.savefig(path, dpi=dpi, metadata=_NO_DATE.get(path.suffix))
        return path
    import io

    from PIL import Image

    buf = io.BytesIO()
    fig.savefig(buf, dpi=dpi, format="png")
    buf.seek(0)
    with Image.open(buf) as img:
        img.convert("RGB").quantize(colors=256).save(path, format="PNG", optimize=True)
    return path


def close(fig: Figure) -> None:
    plt.close(fig)


def _finish(
    fig: Figure, title: str, fontsize: float = 11, rect: tuple[float, float, float, float] | None = None
) -> Figure:
    """`fig` with its title over all panels, the panels laid out around it (inside `rect`, when
    a legend below the panels needs room) each time it is drawn, so later changes to its texts
    (print_ready) are laid out too."""
    fig.suptitle(title, fontsize=fontsize)
    fig.set_layout_engine("tight", rect=rect or (0, 0, 1, 1))
    return fig


def _fault_line(ax, t_fault: float | None = PAPER_FAULT_S, label: bool = False) -> None:
    if t_fault is not None:
        ax.axvline(t_fault, color="0.45", ls=":", lw=1.0, label="fault" if label else None)


def _paper_tels(tels: dict[str, FloatArray]) -> list[tuple[str, str, str, Tel]]:
    return [(name, *CASE_STYLE[name], Tel(tels[name])) for name in PAPER_CASES if name in tels]


LOG_FLOOR_M = 1e-4  # errors below 0.1 mm are drawn at 0.1 mm (the log axis cannot show 0 at t = 0)


def _log_err(ax, t, err, **kw) -> None:
    ax.semilogy(t, np.maximum(err, LOG_FLOOR_M), **kw)


def _floor(ax) -> None:
    """After all lines are drawn (setting a limit freezes the autoscale)."""
    ax.set_ylim(bottom=LOG_FLOOR_M)


def _label3d(ax) -> None:
    for setter, name in ((ax.set_xlabel, "x [m]"), (ax.set_ylabel, "y [m]"), (ax.set_zlabel, "z [m]")):
        setter(name, fontsize=8, labelpad=2)
    ax.tick_params(labelsize=7, pad=0)
    # the box drawn a little smaller inside its panel: the layout does not see a 3D panel's
    # tick labels, which would otherwise reach into the next panel at print-size fonts
    ax.set_box_aspect(None, zoom=0.8)


# --------------------------------------------------------------------------------------------
# Fig. 5-8
# --------------------------------------------------------------------------------------------


def fig5_translation(tels: dict[str, FloatArray]) -> Figure:
    """Fig. 5: positions against the reference, the 3D path, the tracking error."""
    cases = _paper_tels(tels)
    fig = plt.figure(figsize=(12, 7.2))
    gs = fig.add_gridspec(2, 3)
    ref = cases[0][3]
    for i, axis in enumerate(XYZ):
        _position_panel(fig.add_subplot(gs[0, i]), ref, cases, i, axis)
    ax3 = fig.add_subplot(gs[1, 0], projection="3d")
    ax3.plot(*ref.vec("pd").T, "k--", lw=1.0)
    for _, _label, color, tel in cases:
        ax3.plot(*tel.vec("p").T, color=color, lw=1.0)
    _label3d(ax3)
    ax3.set_title("3D path", fontsize=9)
    _tracking_error_panel(fig.add_subplot(gs[1, 1]), cases)
    _after_fault_panel(fig.add_subplot(gs[1, 2]), cases)
    handles, labels = fig.axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=len(labels), frameon=False)
    return _finish(
        fig,
        "Fig. 5 analogue — translational motion (paper spiral; fault: +1 N on rotors 1, 4 and 10 % "
        "loss of effectiveness at 15 s)",
        rect=(0, 0.05, 1, 1),
    )


def _position_panel(ax, ref: Tel, cases: list[tuple[str, str, str, Tel]], i: int, axis: str) -> None:
    """One coordinate of each case's position against the reference."""
    ax.plot(ref.t, ref.vec("pd")[:, i], "k--", lw=1.2, label="reference p_d")
    for name, label, color, tel in cases:
        ax.plot(tel.t, tel.vec("p")[:, i], color=color, lw=1.1, label=label, zorder=CASE_Z[name])
    _fault_line(ax)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"{axis} [m]")
    ax.grid(alpha=0.3)


def _tracking_error_panel(ax, cases: list[tuple[str, str, str, Tel]]) -> None:
    """Each case's tracking error over the whole flight, log scale."""
    for name, label, color, tel in cases:
        _log_err(ax, tel.t, tel.err, color=color, lw=1.0, label=label, zorder=CASE_Z[name])
    _fault_line(ax, label=True)
    _floor(ax)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("‖p − p_d‖ [m] (log)")
    ax.set_title("tracking error", fontsize=9)
    ax.grid(alpha=0.3, which="both")


def _after_fault_panel(ax, cases: list[tuple[str, str, str, Tel]]) -> None:
    """The fault cases' tracking error from a second before the fault, in cm."""
    for _, label, color, tel in cases[1:]:
        after = tel.t >= PAPER_FAULT_S - 1.0
        ax.plot(tel.t[after], 100 * tel.err[after], color=color, lw=1.1, label=label)
    _fault_line(ax)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("‖p − p_d‖ [cm]")
    ax.set_title("after the fault", fontsize=9)
    ax.grid(alpha=0.3)


def fig6_rotation(tels: dict[str, FloatArray]) -> Figure:
    """Fig. 6: Euler angles, their tracking error against q^r from the outer loop, body rates."""
    cases = _paper_tels(tels)
    fig, axes = plt.subplots(3, 3, figsize=(12, 8.4), sharex=True)
    names = ("roll φ", "pitch θ", "yaw ψ")
    for i in range(3):
        for name, label, color, tel in cases:
            z = CASE_Z[name]
            axes[0, i].plot(tel.t, DEG * tel.vec("q")[:, i], color=color, lw=0.9, label=label, zorder=z)
            axes[1, i].plot(tel.t, DEG * (tel.vec("q")[:, i] - tel.vec("qr")[:, i]), color=color, lw=0.8, zorder=z)
            axes[2, i].plot(tel.t, DEG * tel.vec("omega")[:, i], color=color, lw=0.8, zorder=z)
        axes[0, i].set_ylabel(f"{names[i]} [deg]")
        axes[1, i].set_ylabel(f"{names[i].split()[1]} − {names[i].split()[1]}ʳ [deg]")
        axes[2, i].set_ylabel(f"ω_{XYZ[i]} [deg/s]")
        axes[2, i].set_xlabel("t [s]")
        for r in range(3):
            _fault_line(axes[r, i])
            axes[r, i].grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    for ax in axes.flat:
        ax.ticklabel_format(axis="y", useOffset=False)
    return _finish(
        fig,
        "Fig. 6 analogue — rotational motion: Euler angles (top), tracking error against the outer loop's "
        "q^r (middle), body rates (bottom)\nthe small 2.5 Hz ripple comes from (18e) being active almost "
        "always (a property of the method, see report)",
        fontsize=10.5,
    )


def fig7_estimates(tels: dict[str, FloatArray]) -> Figure:
    """Fig. 7: the online estimates (17), (27) against the true values (11), (23)."""
    cases = _paper_tels(tels)
    fig = plt.figure(figsize=(13, 7.6))
    gs = fig.add_gridspec(3, 4)
    ax = fig.add_subplot(gs[:, 0])
    for _, label, color, tel in cases:
        ax.plot(tel.t, tel.col("sigma_p_hat"), color=color, lw=1.2, label=f"σ̂ ({label})")
    for _, label, color, tel in cases[:2]:
        ax.plot(tel.t, tel.col("sigma_p_true"), color=color, ls="--", lw=1.0, alpha=0.8, label=f"true ({label})")
    _fault_line(ax)
    ax.set_title("σ_p = m / σ_T [kg]", fontsize=10)
    ax.set_ylabel("σ_p [kg]")
    ax.set_xlabel("t [s]")
    ax.grid(alpha=0.3)
    handles, labels = ax.get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=3, frameon=False)
    groups = (
        ("sigma_p0", "σ_p0 = (r(q)σ_T0 + wind)/m [m/s²]", "σ_p0", "m/s²"),
        ("sigma_q", "σ_q = I / σ_τ [kg m²]", "σ_q", "kg m²"),
        ("sigma_q0", "σ_q0 = σ_τ0 / I [rad/s²]", "σ_q0", "rad/s²"),
    )
    for c, (key, title, symbol, unit) in enumerate(groups, start=1):
        for i in range(3):
            ax = fig.add_subplot(gs[i, c])
            for _, _label, color, tel in cases:
                ax.plot(tel.t, tel.vec(f"{key}_hat")[:, i], color=color, lw=1.1)
            for _, _label, color, tel in cases[:2]:
                ax.plot(tel.t, tel.vec(f"{key}_true")[:, i], color=color, ls="--", lw=0.9, alpha=0.8)
            _fault_line(ax)
            ax.set_ylabel(f"{symbol},{XYZ[i]} [{unit}]")
            ax.grid(alpha=0.3)
            ax.tick_params(labelsize=8)
            if i == 0:
                ax.set_title(title, fontsize=10)
            if i == 2:
                ax.set_xlabel("t [s]")
            else:  # one time axis per column, labelled at its foot
                ax.tick_params(labelbottom=False)
    return _finish(
        fig,
        "Fig. 7 analogue — online estimates (solid) against the true values (dashed); without "
        "adaptation the estimates stay at their initial values",
        rect=(0, 0.08, 1, 1),
    )


def fig8_inputs(tels: dict[str, FloatArray], cfg: ControllerConfig | None = None) -> Figure:
    """Fig. 8: commanded (u_T, u_tau) and applied (T, tau) wrench with their bounds."""
    cfg = cfg or ControllerConfig.paper()
    b, mg = cfg.bounds, cfg.params.hover_thrust
    cases = _paper_tels(tels)
    fig, axes = plt.subplots(4, 2, figsize=(12, 9), sharex=True)
    rows = (
        ("uT", "thrust", "T [N]"),
        ("u_tau_x", "torque_x", "τ_x [N·m]"),
        ("u_tau_y", "torque_y", "τ_y [N·m]"),
        ("u_tau_z", "torque_z", "τ_z [N·m]"),
    )
    for r, (cmd, applied, ylabel) in enumerate(rows):
        _input_row(axes, r, cases, cmd, applied, ylabel, b, mg)
    axes[0, 0].set_title(
        f"commanded (u_T, u_τ); dashed: (6) |u_T − m g| ≤ {b.uT_halfwidth:g} N, ‖u_τ‖ ≤ {b.tau_max:g} N·m", fontsize=9.5
    )
    axes[0, 1].set_title(
        f"applied through the fault model (5) (T, τ); dashed: (3) |T − m g| ≤ {b.T_bar:g} N, ‖τ‖ ≤ {b.tau_bar:g} N·m",
        fontsize=9.5,
    )
    for c in range(2):
        axes[3, c].set_xlabel("t [s]")
    handles = [plt.Line2D([], [], color=color, lw=1.2, label=label) for _, label, color, _ in cases]
    handles += [
        plt.Line2D([], [], color="crimson", ls="--", lw=1.0, label="input bounds"),
        plt.Line2D([], [], color="0.5", lw=0.6, label=f"m g = {mg:.2f} N"),
    ]
    fig.legend(handles=handles, loc="lower center", ncol=5, fontsize=8.5, frameon=False)
    return _finish(
        fig, "Fig. 8 analogue — control commands (left) and applied force and torques (right)", rect=(0, 0.03, 1, 1)
    )


def _input_row(axes, r: int, cases, cmd: str, applied: str, ylabel: str, b, mg: float) -> None:
    """Row `r`: one input commanded (left) and applied (right), with its bounds (around m g for the thrust)."""
    for name, label, color, tel in cases:
        axes[r, 0].plot(tel.t, tel.col(cmd), color=color, lw=0.8, label=label, zorder=CASE_Z[name])
        axes[r, 1].plot(tel.t, tel.col(applied), color=color, lw=0.8, label=label, zorder=CASE_Z[name])
    if r == 0:
        for c, half in ((0, b.uT_halfwidth), (1, b.T_bar)):
            for sgn in (-1, 1):
                axes[0, c].axhline(mg + sgn * half, color="crimson", ls="--", lw=1.0)
            axes[0, c].axhline(mg, color="0.5", lw=0.6)
    else:
        for c, lim in ((0, b.tau_max), (1, b.tau_bar)):
            for sgn in (-1, 1):
                axes[r, c].axhline(sgn * lim, color="crimson", ls="--", lw=1.0)
            axes[r, c].set_ylim(-1.15 * lim, 1.15 * lim)
    for c in range(2):
        axes[r, c].set_ylabel(ylabel)
        axes[r, c].grid(alpha=0.3)
        _fault_line(axes[r, c])


# --------------------------------------------------------------------------------------------
# Fig. 9-11
# --------------------------------------------------------------------------------------------


def fig9_convergence(tels: dict[str, FloatArray], far_starts) -> Figure:
    """Fig. 9: several initial positions (left), smooth against waypoint references (right)."""
    fig = plt.figure(figsize=(12, 8.4))
    gs = fig.add_gridspec(2, 2)
    nominal = Tel(tels["paper-nominal"])
    starts = [(p0, Tel(tels[far_start_name(p0)])) for p0 in far_starts]
    colors = plt.cm.tab10(np.arange(len(starts)) % 10)
    _far_start_paths(fig.add_subplot(gs[0, 0], projection="3d"), nominal, starts, colors)
    _far_start_errors(fig.add_subplot(gs[1, 0]), tels, nominal, starts, colors)
    wp, wpn = Tel(tels["waypoints"]), Tel(tels["waypoints-noadapt"])
    _reference_paths(fig.add_subplot(gs[0, 1], projection="3d"), nominal, wp)
    _reference_errors(fig.add_subplot(gs[1, 1]), tels, nominal, wp, wpn)
    return _finish(fig, "Fig. 9 analogue — region of convergence (left) and a non-smooth reference (right), fault-free")


def _far_start_paths(ax, nominal: Tel, starts: list[tuple[tuple[float, float, float], Tel]], colors) -> None:
    """The 3D paths from each far start, against the spiral."""
    ax.plot(*nominal.vec("pd").T, "k--", lw=1.0, label="reference (spiral)")
    for (p0, tel), col in zip(starts, colors):
        ax.plot(*tel.vec("p").T, color=col, lw=0.9, label="p(0) = [" + ", ".join(f"{x:g}" for x in p0) + "] m")
        ax.scatter(*p0, color=col, s=12)
    _label3d(ax)
    ax.set_title("different initial positions (from rest); dots: p(0)", fontsize=9)
    ax.legend(fontsize=6.5, loc="upper left", bbox_to_anchor=(-0.12, 1.02))


def _far_start_errors(
    ax, tels: dict[str, FloatArray], nominal: Tel, starts: list[tuple[tuple[float, float, float], Tel]], colors
) -> None:
    """The far starts' tracking errors, with the paper's laws and with anti-windup, and the paper's start."""
    for (p0, tel), col in zip(starts, colors):
        _log_err(ax, tel.t, tel.err, color=col, lw=0.9)
        aw = tels.get(far_start_name(p0, anti_windup=True))
        if aw is not None:
            _log_err(ax, Tel(aw).t, Tel(aw).err, color=col, lw=0.8, ls="--")
    _log_err(
        ax,
        nominal.t,
        nominal.err,
        color="k",
        lw=0.9,
        label="the paper's start p(0) = [11, 0, 20] m, v(0) = [0, 2, 0] m/s",
    )
    _floor(ax)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("‖p − p_d‖ [m] (log)")
    ax.set_title("tracking error (colours as above); solid: the paper's laws, dashed: with anti-windup", fontsize=9)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7.5, loc="lower left")


def _reference_paths(ax, nominal: Tel, wp: Tel) -> None:
    """The 3D paths along the smooth spiral and the waypoints, with their references."""
    ax.plot(*nominal.vec("pd").T, "k--", lw=0.9)
    ax.plot(*nominal.vec("p").T, color="tab:blue", lw=1.0, label="smooth (spiral)")
    ax.plot(*wp.vec("pd").T, color="0.3", ls=":", lw=0.9)
    ax.plot(*wp.vec("p").T, color="tab:red", lw=1.0, label="non-smooth (waypoints)")
    _label3d(ax)
    ax.legend(fontsize=8)
    ax.set_title("smooth and non-smooth references (dashed/dotted)", fontsize=9)


def _reference_errors(ax, tels: dict[str, FloatArray], nominal: Tel, wp: Tel, wpn: Tel) -> None:
    """Tracking errors along the spiral and the waypoints (with and without adaptation, with anti-windup)."""
    _log_err(ax, nominal.t, nominal.err, color="tab:blue", lw=0.9, label="smooth spiral, adaptive")
    _log_err(ax, wp.t, wp.err, color="tab:red", lw=0.9, label="waypoints, adaptive")
    _log_err(ax, wpn.t, wpn.err, color="tab:purple", lw=0.9, ls="--", label="waypoints, no adaptation")
    ax.set_title("tracking error", fontsize=9)
    if "waypoints-aw" in tels:
        wpa = Tel(tels["waypoints-aw"])
        _log_err(ax, wpa.t, wpa.err, color="tab:olive", lw=0.9, ls="-.", label="waypoints, adaptive with anti-windup")
    _floor(ax)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("‖p − p_d‖ [m] (log)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)


def _adapt_pair(tels, name) -> tuple[Tel, Tel]:
    return Tel(tels[name]), Tel(tels[f"{name}-noadapt"])


def _error_panel(ax, a: Tel, n: Tel):
    """The tracking error with and without adaptation, in cm."""
    ax.plot(a.t, 100 * a.err, color="tab:blue", lw=1.1, label="adaptive")
    ax.plot(n.t, 100 * n.err, color="tab:red", lw=1.1, label="no adaptation")
    ax.set_ylabel("‖p − p_d‖ [cm]")
    ax.grid(alpha=0.3)
    return ax


def fig10_gust(tels: dict[str, FloatArray], t_gust: float, gust_s: float) -> Figure:
    """Fig. 10: a wind gust with and without adaptation; the gust enters sigma_p0."""
    a, n = _adapt_pair(tels, "gust")
    fig, axes = plt.subplots(2, 1, figsize=(10, 7), sharex=True)
    ax = _error_panel(axes[0], a, n)
    ax.axvspan(t_gust, t_gust + gust_s, color="0.85", label="gust")
    ax.legend(fontsize=9, loc="upper left")
    ax = axes[1]
    mass = a.col("mass")
    wind = a.vec("sigma_p0_true")  # (11): (r(q) σ_T0 + w)/m with σ_T0 = 0 in this study: w/m
    for i, (axis, color) in enumerate(zip(XYZ, ("tab:blue", "tab:orange", "tab:green"))):
        ax.plot(a.t, a.vec("sigma_p0_hat")[:, i], color=color, lw=1.1, label=f"σ̂_p0,{axis} (adaptive)")
        ax.plot(a.t, wind[:, i], color=color, ls="--", lw=1.0, label=f"true σ_p0,{axis} = w_{axis}/m")
    ax.axvspan(t_gust, t_gust + gust_s, color="0.85")
    ax.set_ylabel("σ_p0 [m/s²]")
    ax.set_xlabel("t [s]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, ncol=3)
    peak = float(np.max(np.linalg.norm(a.vec("sigma_p0_true"), axis=1) * mass))
    return _finish(
        fig,
        f"Fig. 10 analogue — wind gust (1 − cos force pulse, peak {peak:.2g} N along x, "
        f"{t_gust:g}–{t_gust + gust_s:g} s)",
    )


def fig11_mass(tels: dict[str, FloatArray]) -> Figure:
    """Fig. 11: mass decreasing during flight, with and without adaptation."""
    a, n = _adapt_pair(tels, "mass-drop")
    fig, axes = plt.subplots(2, 1, figsize=(10, 7), sharex=True)
    ax = _error_panel(axes[0], a, n)
    ax.legend(fontsize=9)
    ax = axes[1]
    ax.plot(a.t, a.col("sigma_p_hat"), color="tab:blue", lw=1.2, label="σ̂_p (adaptive)")
    ax.plot(n.t, n.col("sigma_p_hat"), color="tab:red", lw=1.0, label="σ̂_p (no adaptation: fixed)")
    ax.plot(a.t, a.col("sigma_p_true"), "k--", lw=1.0, label="true σ_p = m(t)")
    ax.set_ylabel("σ_p = m / σ_T [kg]")
    ax.set_xlabel("t [s]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=9)
    m0, m1 = float(a.col("mass")[0]), float(a.col("mass")[-1])
    return _finish(
        fig,
        f"Fig. 11 analogue — mass falling from {m0:.3f} kg to {m1:.3f} kg during flight "
        f"({100 * (1 - m1 / m0):.1f} %, inertia scaled with it)",
    )


# --------------------------------------------------------------------------------------------
# The envelope
# --------------------------------------------------------------------------------------------


ENVELOPE_STYLE = {False: ("tab:blue", "alone"), True: ("tab:orange", "with the paper's fault")}


def fig_envelope(sweeps: list[Sweep], bounds: dict[str, dict], limits: tuple[float, float]) -> Figure:
    """Peak error after the fault and mean error over the last 5 s against the fault size, one
    column per axis, one row per T-bar; hollow markers: not tolerated."""
    t_bars = sorted({s.T_bar for s in sweeps})
    axes_keys = [k for k in AXIS if any(s.axis == k for s in sweeps)]
    fig, axes = plt.subplots(
        len(t_bars), len(axes_keys), figsize=(4.4 * len(axes_keys), 3.6 * len(t_bars)), squeeze=False
    )
    for r, tb in enumerate(t_bars):
        for c, key in enumerate(axes_keys):
            ax = axes[r, c]
            for s in (s for s in sweeps if s.T_bar == tb and s.axis == key):
                _envelope_sweep(ax, s, bounds[s.key]["command_set"])
            _envelope_claim(ax, key)
            _envelope_axes(ax, key, tb, limits)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=len(labels), fontsize=8, frameon=False)
    return _finish(
        fig,
        f"Fault-tolerance envelope (Section 6.2.1), fault at 15 s: filled = tolerated, hollow = not; grey lines: "
        f"limits {limits[0]:g} m (peak) and {limits[1]:g} m (dashed, last 5 s)\ndotted: hover-feasibility "
        "bound of the command set Ω_T (same colour as its sweep); dash-dot: the paper's claim; errors "
        "clipped to [1 mm, 100 m]",
        fontsize=10,
        rect=(0, 0.04, 1, 1),
    )


def _envelope_sweep(ax, s: Sweep, hover_bound) -> None:
    """One sweep's errors against the fault size (hollow where not tolerated), and the edges of
    its command set's hover-feasible interval inside the grid."""
    axis = AXIS[s.axis]
    color, what = ENVELOPE_STYLE[s.combined]
    pts = s.sorted_points()
    x = np.array([p.magnitude * axis.scale for p in pts])
    for attr, marker, ls, name in (
        ("peak_m", "o", "-", "peak after fault"),
        ("last5_m", "s", "--", "mean last 5 s"),
    ):
        y = np.array([np.nan if getattr(p, attr) is None else getattr(p, attr) for p in pts], float)
        y = np.clip(y, 1e-3, 1e2)
        ax.plot(x, y, color=color, ls=ls, lw=0.9, label=f"{name}, {what}")
        tol = np.array([p.tolerated for p in pts])
        ax.scatter(x[tol], y[tol], color=color, marker=marker, s=14, zorder=3)
        ax.scatter(x[~tol], y[~tol], facecolors="none", edgecolors=color, marker=marker, s=14, zorder=3)
    if hover_bound is not None:
        for edge in hover_bound:
            if min(s.grid) < edge < max(s.grid):
                ax.axvline(edge * axis.scale, color=color, ls=":", lw=1.2)


def _envelope_claim(ax, key: str) -> None:
    """The paper's claimed fault size on this axis (both signs for the additive faults)."""
    axis = AXIS[key]
    for sgn in (1,) if key == "loe" else (-1, 1):
        ax.axvline(
            sgn * axis.claim * axis.scale,
            color="crimson",
            ls="-.",
            lw=1.0,
            label="paper's claim" if sgn > 0 else None,
        )


def _envelope_axes(ax, key: str, tb: float, limits: tuple[float, float]) -> None:
    """The tolerance limits, the log scale and the labels of one panel."""
    axis = AXIS[key]
    ax.axhline(limits[0], color="0.3", lw=0.8)
    ax.axhline(limits[1], color="0.3", lw=0.8, ls="--")
    ax.set_yscale("log")
    ax.set_ylim(1e-3, 1.5e2)
    ax.set_xlabel(f"{axis.label} [{axis.unit}]", fontsize=8.5)
    ax.set_ylabel("error [m]")
    ax.set_title(f"T̄ = {tb:g} N", fontsize=10)
    ax.grid(alpha=0.3, which="both")
