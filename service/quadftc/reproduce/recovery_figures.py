"""The recovery studies' figures: the controllers on the paper fault, the sensitivity of the
recovery, and what the estimates learn (the model mismatch beside each estimate's error)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")  # headless: before pyplot is imported anywhere in this process

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from quadftc.reproduce import recovery as rc
from quadftc.reproduce.identifiability import thrust_directions
from quadftc.sim.presets import PAPER_FAULT_S
from quadftc.sim.telemetry import INDEX, span
from quadftc.types import FloatArray

COLORS = {"paper": "tab:orange", "tuned": "tab:blue", "no-adaptation": "tab:green", "pid": "tab:purple"}
FLOOR_M = 1e-4  # errors below 0.1 mm are drawn at 0.1 mm (a log axis cannot show 0)


def fig_controllers(tels: dict[str, FloatArray]) -> Figure:
    """Position error of each controller on the paper fault, whole run and after the fault."""
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2))
    for c in rc.CONTROLLERS:
        d = tels.get(rc.comparison_name(c, "paper-fault"))
        if d is None:
            continue
        t, err = d[:, INDEX["t"]], d[:, INDEX["err"]]
        kw = {"color": COLORS[c], "lw": 1.1, "label": rc.CONTROLLER_LABELS[c]}
        axes[0].semilogy(t, np.maximum(err, FLOOR_M), **kw)
        after = t >= PAPER_FAULT_S
        axes[1].plot(t[after], 100 * err[after], **kw)
    for ax in axes:
        ax.axvline(PAPER_FAULT_S, color="0.45", ls=":", lw=1.0)
        ax.set_xlabel("time t [s]")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("position error ‖p − p_d‖ [m] (log)")
    axes[0].set_ylim(bottom=FLOOR_M)
    axes[1].axhline(5.0, color="crimson", ls="--", lw=0.9, label="5 cm recovery band")
    axes[1].set_ylabel("position error after the fault [cm]")
    axes[1].legend(fontsize=8)
    fig.suptitle("Paper fault at 15 s: the four controllers (same plant, mixer and input sets)", fontsize=11)
    fig.tight_layout()
    return fig


def fig_sensitivity(rows: list[dict]) -> Figure:
    """Peak error after the fault and nominal RMSE for each parameter at half and twice the paper's value."""
    fig, axes = plt.subplots(1, 2, figsize=(12, 5.2), sharey=True)
    base, variations = rows[0], rows[1:]
    params = list(dict.fromkeys(r["param"] for r in variations))
    y = {p: i for i, p in enumerate(params)}
    for ax, key, scale, unit in (
        (axes[0], "max_err_post_fault_m", 100.0, "peak error after the fault [cm]"),
        (axes[1], "nominal_rmse_m", 1000.0, "RMSE before the fault (nominal) [mm]"),
    ):
        if base[key] is not None:
            ax.axvline(scale * base[key], color="0.3", ls="--", lw=1.0, label="paper's gains")
        lo_done = hi_done = False
        for r in variations:
            if r[key] is None or r["status"] != "finished":
                continue
            low = _is_lower(r, variations)
            marker, color = ("v", "tab:blue") if low else ("^", "tab:red")
            label = None
            if low and not lo_done:
                label, lo_done = "smaller value", True
            elif not low and not hi_done:
                label, hi_done = "larger value", True
            ax.plot(scale * r[key], y[r["param"]], marker, color=color, ms=7, label=label)
        ax.set_xscale("log")
        ax.set_xlabel(unit)
        ax.grid(alpha=0.3, which="both")
        if ax.get_legend_handles_labels()[0]:  # a quick study may have no finished flight to mark
            ax.legend(fontsize=8, loc="lower right")
    axes[0].set_yticks(range(len(params)), params)
    axes[0].invert_yaxis()
    fig.suptitle("Sensitivity of the paper fault to each parameter (one at a time; half and twice)", fontsize=11)
    fig.tight_layout()
    return fig


def _is_lower(r: dict, rows: list[dict]) -> bool:
    """Whether r is its parameter's smaller value (the ε¹ reading counts as the larger rate)."""
    same = [x["value"] for x in rows if x["param"] == r["param"]]
    if not isinstance(r["value"], (int, float)) or isinstance(r["value"], bool) or len(same) < 2:
        return False
    return bool(r["value"] == min(same))


def fig_identifiability(tels: dict[str, FloatArray]) -> Figure:
    """Paper fault: each estimate's error beside the model mismatch it contributes to."""
    fig, axes = plt.subplots(2, 2, figsize=(12, 6.8), sharex=True)
    for col, c in enumerate(("paper", "tuned")):
        d = tels.get(rc.comparison_name(c, "paper-fault"))
        if d is None:
            continue
        t = d[:, INDEX["t"]]
        r_uT = thrust_directions(d[:, span("q")]) * d[:, INDEX["uT"], None]
        gain = r_uT[:, 2] * (1.0 / d[:, INDEX["sigma_p_hat"]] - 1.0 / d[:, INDEX["sigma_p_true"]])
        e_p0 = d[:, span("sigma_p0_hat")] - d[:, span("sigma_p0_true")]
        ax = axes[0, col]
        ax.plot(t, e_p0[:, 2], color="tab:orange", lw=1.0, label="σ̂p0,z − σp0,z")
        ax.plot(t, gain, color="tab:green", lw=1.0, label="r_z u_T (1/σ̂p − 1/σp)")
        ax.plot(t, e_p0[:, 2] + gain, color="k", lw=1.3, label="vertical mismatch (their sum)")
        ax.set_ylabel("vertical acceleration [m/s²]")
        ax.set_title(rc.CONTROLLER_LABELS[c], fontsize=10)
        e_q0 = d[:, span("sigma_q0_hat")] - d[:, span("sigma_q0_true")]
        e_q = d[:, span("q")] - d[:, span("qr")]
        ax = axes[1, col]
        ax.plot(t, e_q0[:, 0], color="tab:red", lw=1.0, label="σ̂q0,x − σq0,x [rad/s²]")
        ax.plot(t, e_p0[:, 1], color="tab:blue", lw=1.0, label="σ̂p0,y − σp0,y [m/s²]")
        ax.plot(t, -9.81 * e_q[:, 0], color="k", lw=1.0, label="−g (φ − φʳ): tilt offset [m/s²]")
        ax.set_ylabel("rotation bias [rad/s²], lateral compensation [m/s²]")
        ax.set_xlabel("time t [s]")
    for ax in axes.flat:
        ax.axvline(PAPER_FAULT_S, color="0.45", ls=":", lw=1.0)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(
        "What the estimates learn on the paper fault: the thrust gain and the vertical bias only as a sum (top);\n"
        "the torque bias slowly by (27), its remainder held as a tilt that σ̂p0 absorbs (bottom)",
        fontsize=10,
    )
    fig.tight_layout()
    return fig
