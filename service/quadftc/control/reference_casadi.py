"""The paper's spiral reference (quadftc.control.reference.PaperSpiral) as CasADi functions, so a
controller built from generated C has its built-in reference generator in the same C.

`spiral_function` gives p_d, p_dot_d, p_ddot_d at one time, `spiral_horizon_function` what the
outer loop reads at an outer step: the reference at the step and p_ddot_d at the start of each
of the Np intervals of the MPC's horizon (OuterLoop.step's CHOICE), with the formulas of
PaperSpiral.eval_many in the same order.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from quadftc.control.config import ControllerConfig
from quadftc.control.reference import PaperSpiral


def _spiral(ref: PaperSpiral, t: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
    """(pd, pd_dot, pd_ddot) at t, as PaperSpiral.eval_many on one sample."""
    T, W = ref.T, ref.W
    tau = ca.fmin(ca.fmax(t / T, 0.0), 1.0)
    inside = ca.logic_and(t > 0.0, t < T)
    s = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)
    sd = ca.if_else(inside, 30.0 * tau**2 * (1.0 - tau) ** 2 / T, 0.0)
    sdd = ca.if_else(inside, 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau) / T**2, 0.0)
    R, Rd, Rdd = ref.R0 * (1.0 - s), -ref.R0 * sd, -ref.R0 * sdd
    c, sn = ca.cos(W * t), ca.sin(W * t)
    p = ca.vertcat(R * c, R * sn, ref.Z0 * (1.0 - s))
    v = ca.vertcat(Rd * c - R * W * sn, Rd * sn + R * W * c, -ref.Z0 * sd)
    a = ca.vertcat(
        Rdd * c - 2.0 * Rd * W * sn - R * W**2 * c,
        Rdd * sn + 2.0 * Rd * W * c - R * W**2 * sn,
        -ref.Z0 * sdd,
    )
    return p, v, a


def spiral_function(ref: PaperSpiral, name: str = "quadftc_spiral") -> ca.Function:
    """t [s] -> (pd [m], pd_dot [m/s], pd_ddot [m/s^2])."""
    t = ca.SX.sym("t")
    p, v, a = _spiral(ref, t)
    return ca.Function(name, [t], [p, v, a], ["t"], ["pd", "pd_dot", "pd_ddot"])


def spiral_horizon_function(
    cfg: ControllerConfig, ref: PaperSpiral, name: str = "quadftc_spiral_horizon"
) -> ca.Function:
    """t of an outer step [s] -> (pd, pd_dot at t, pdd (3 Np): p_ddot_d at t + j N Delta, j < Np)."""
    t = ca.SX.sym("t")
    offsets = np.arange(cfg.mpc.Np) * cfg.outer_period  # as OuterLoop's horizon times
    p, v, _ = _spiral(ref, t + float(offsets[0]))
    pdd = [_spiral(ref, t + float(o))[2] for o in offsets]
    return ca.Function(name, [t], [p, v, ca.vertcat(*pdd)], ["t"], ["pd", "pd_dot", "pdd"])
