"""The sufficient stability conditions (C1), (C2) of Theorem 1 for the Section 6 parameters, and
the graphical method of Section 6.1 (Fig. 3: both sides of (C2) against Delta for several c_p;
Fig. 4: the (C1) region in (eps, c_p)) as matplotlib Figures. The numbers come from
quadftc.control.stability."""

from __future__ import annotations

from dataclasses import asdict

import numpy as np

from quadftc.control.config import ControllerConfig
from quadftc.control.stability import SECTION6, check_config, stability_conditions

C_P_CURVES: tuple[float, ...] = (5.0, 7.0, 9.0, 12.0)  # c_q = c_p, as Section 6 chooses


def stability_numbers(cfg: ControllerConfig | None = None) -> dict:
    """(C1), (C2) and the admissible ranges at the Section 6 configuration, plus Delta_max for
    each c_p of the Fig. 3 analogue (c_q = c_p, eps and N of the configuration)."""
    cfg = cfg or ControllerConfig.paper()
    g = cfg.gains
    r = check_config(cfg)
    per_cp = {}
    for c in C_P_CURVES:
        s = stability_conditions(cfg.dt, cfg.N, g.eps, c, c)
        per_cp[f"{c:g}"] = {"dt_max_s": s.dt_max, "dt_min_s": s.dt_min, "eps_max": s.eps_max, "c1": s.c1, "c2": s.c2}
    return {
        "parameters": {"dt_s": cfg.dt, "N": cfg.N, "eps": g.eps, "c_p": g.c_p, "c_q": g.c_q},
        "constants": asdict(SECTION6),
        "c1": r.c1,
        "c1_lhs": r.c1_lhs,
        "c1_rhs": r.c1_rhs,
        "c2": r.c2,
        "c2_lhs": r.c2_lhs,
        "c2_rhs": r.c2_rhs,
        "lambda_min_C": r.lambda_min_C,
        "eps_max": r.eps_max,
        "dt_max_s": r.dt_max,
        "dt_min_s": r.dt_min,
        "c_p_min": r.c_p_min,
        "per_c_p": per_cp,
    }


def _pyplot():
    """pyplot on the headless Agg backend, imported only when a figure is drawn."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_c2(cfg: ControllerConfig | None = None):
    """Fig. 3 analogue: LHS and RHS of (C2) against Delta; (C2) holds where RHS >= LHS."""
    plt = _pyplot()
    cfg = cfg or ControllerConfig.paper()
    dts = np.linspace(2e-4, 0.035, 400)
    fig, ax = plt.subplots(figsize=(7.5, 5.6))
    _c2_curves(ax, plt, cfg, dts)
    r = check_config(cfg)
    ax.axvline(cfg.dt * 1e3, color="tab:red", ls="--", lw=1.2, label=f"Δ = {cfg.dt * 1e3:g} ms (Section 6)")
    ax.plot([cfg.dt * 1e3], [r.c2_lhs], "o", color="tab:red", ms=5)
    _c2_labels(ax, cfg, dts, r)
    fig.tight_layout()
    return fig


def _c2_curves(ax, plt, cfg: ControllerConfig, dts: np.ndarray) -> None:
    """The LHS of (C2), and its RHS with the Delta_max it gives for each c_p of C_P_CURVES."""
    g = cfg.gains
    lhs = [stability_conditions(float(d), cfg.N, g.eps, g.c_p, g.c_q).c2_lhs for d in dts]
    ax.plot(dts * 1e3, lhs, color="k", lw=2, label="LHS  ϵ/Δ + Δ(γ_p N + ζ(N−1) + γ_q)")
    colors = plt.cm.viridis(np.linspace(0.0, 0.85, len(C_P_CURVES)))
    for c, col in zip(C_P_CURVES, colors):
        s_all = [stability_conditions(float(d), cfg.N, g.eps, c, c) for d in dts]
        ax.plot(
            dts * 1e3,
            [s.c2_rhs for s in s_all],
            color=col,
            lw=1.6,
            label=f"RHS, c_p = c_q = {c:g}"
            + (f"  (Δ_max = {s_all[0].dt_max * 1e3:.1f} ms)" if s_all[0].dt_max > 0 else ""),
        )
        dmax = s_all[0].dt_max
        if dmax > 0:
            ax.axvline(dmax * 1e3, color=col, ls=":", lw=1)


def _c2_labels(ax, cfg: ControllerConfig, dts: np.ndarray, r) -> None:
    """Axes, the title with the configuration's own (C2) values, and the legend below the plot."""
    g = cfg.gains
    ax.set_xlabel("inner sampling period Δ [ms]")
    ax.set_ylabel("(C2) terms [–]")
    ax.set_ylim(0, 8)
    ax.set_xlim(0, dts[-1] * 1e3)
    ax.set_title(
        f"(C2) against Δ  (N = {cfg.N}, ε = {g.eps:g}; dotted: Δ_max per c_p)\n"
        f"at c_p = {g.c_p:g}, Δ = {cfg.dt * 1e3:g} ms: LHS {r.c2_lhs:.3f} ≤ RHS {r.c2_rhs:.3f}",
        fontsize=10,
    )
    ax.grid(alpha=0.3)
    ax.legend(
        fontsize=8,
        loc="upper center",
        bbox_to_anchor=(0.5, -0.13),
        ncol=2,
        frameon=False,
        title="RHS = 2λ_min(C)(ρ_s − µ) − c_p η (N−1) Δ;  (C2) holds where RHS ≥ LHS",
        title_fontsize=8,
    )


def plot_c1(cfg: ControllerConfig | None = None):
    """Fig. 4 analogue: where (C1) c_p c_q / eps > alpha^2/4 holds in (eps, c_p) with c_q = c_p,
    and where (C1) and (C2) both hold at the configuration's Delta and N."""
    plt = _pyplot()
    cfg = cfg or ControllerConfig.paper()
    fig, ax = plt.subplots(figsize=(7.0, 4.4))
    _c1_regions(ax, cfg, eps=np.linspace(0.001, 1.0, 200), top=15.0)
    _c1_configuration(ax, cfg)
    _c1_labels(ax, plt, cfg)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def _c1_regions(ax, cfg: ControllerConfig, eps: np.ndarray, top: float) -> None:
    """Shade where (C1) holds and where (C1) and (C2) both hold, and draw the (C1) boundary."""
    g = cfg.gains
    c1_edge = SECTION6.alpha * np.sqrt(eps) / 2.0  # (C1): c_p^2 / eps > alpha^2 / 4 with c_q = c_p
    # (C1) and (C2): c_p above the smallest admissible gain at this eps (c_q / c_p = 1 kept)
    both_edge = np.array([stability_conditions(cfg.dt, cfg.N, float(e), g.c_p, g.c_p).c_p_min for e in eps])
    ax.fill_between(eps, c1_edge, top, color="#c6dbef", lw=0)
    ok = np.isfinite(both_edge) & (both_edge < top)
    ax.fill_between(eps[ok], both_edge[ok], top, color="#6baed6", lw=0)
    ax.set_ylim(0, top)
    ax.set_xlim(0, 1.0)
    ax.plot(eps, c1_edge, color="k", lw=1.2)


def _c1_configuration(ax, cfg: ControllerConfig) -> None:
    """The Section 6 point (eps, c_p), its eps_max (x) and its smallest admissible c_p."""
    g = cfg.gains
    r = check_config(cfg)
    ax.plot([g.eps], [g.c_p], "o", color="tab:red", ms=6)
    ax.annotate(
        f"Section 6: ε = {g.eps:g}, c_p = c_q = {g.c_p:g}\n"
        f"ε_max(c_p = {g.c_p:g}) = {r.eps_max:.3f} (×)\n"
        f"c_p,min(ε = {g.eps:g}) = {r.c_p_min:.2f}",
        (g.eps, g.c_p),
        xytext=(0.40, 11.0),
        fontsize=8.5,
        arrowprops={"arrowstyle": "->", "lw": 0.8},
    )
    if r.eps_max > 0:
        ax.plot([r.eps_max], [g.c_p], "x", color="tab:red", ms=7)


def _c1_labels(ax, plt, cfg: ControllerConfig) -> None:
    """Axes, title and the legend of the shaded regions."""
    from matplotlib.patches import Patch

    ax.set_xlabel("singular-perturbation parameter ε [–]")
    ax.set_ylabel("gain c_p = c_q [1/s]")
    ax.set_title(
        f"(C1) c_p c_q/ε > α²/4 (α = {SECTION6.alpha:g}); with (C2) at Δ = {cfg.dt * 1e3:g} ms, N = {cfg.N}",
        fontsize=10,
    )
    ax.legend(
        handles=[
            Patch(color="#c6dbef", label="(C1) holds"),
            Patch(color="#6baed6", label="(C1) and (C2) hold"),
            plt.Line2D([], [], color="k", lw=1.2, label="(C1) boundary c_p = α√ε / 2"),
        ],
        fontsize=8,
        loc="lower right",
    )
