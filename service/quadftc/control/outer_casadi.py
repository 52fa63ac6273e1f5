"""The outer loop's maths around the SQP as CasADi functions, the source a C code generator works
from, beside the inner loop's (quadftc.control.inner_casadi) and the MPC's preparation
(quadftc.control.mpc.prepare_casadi).

Each function repeats the formulas of its Python reference in the same order, with the
configuration folded in as constants:

- `outer_prepare_function`: the errors (10) and LyapunovMPC.prepare (u_p (12), the Lemma-1 point
  (21), the relaxed (18e), the NLP's parameter vector);
- `warm_shift_function`: the shifted warm start of LyapunovMPC._starts;
- `check_function`: LyapunovMPC.violation and .contraction, the check every returned point passes;
- `outer_finish_function`: the receding-horizon sample (19) and the adaptive law (17) of
  OuterLoop.step, with the estimate floor and the anti-windup CHOICE;
- `cost_function`: (18a) at a point, for the fallback's record.

The control flow (which attempt runs, when to fall back) is not here: a caller runs it. With
`tunable`, a function takes a last input `config` (quadftc.control.casadi_tunable.Tunable) in place
of the folded gains and bounds it reads.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from quadftc.control.casadi_tunable import Tunable
from quadftc.control.config import ControllerConfig
from quadftc.control.mpc.layout import NQ, Layout
from quadftc.control.mpc.nlp import nlp_expressions
from quadftc.control.mpc.prepare_casadi import _thrust_direction, prepare_expressions


def _tunable(cfg: ControllerConfig, tunable: bool) -> tuple[Tunable, list[ca.SX], list[str]]:
    """The values a function reads, and its extra input (none when they are folded)."""
    if not tunable:
        return Tunable.constants(cfg), [], []
    t, config = Tunable.symbols()
    return t, [config], ["config"]


def outer_prepare_function(
    cfg: ControllerConfig, name: str = "quadftc_outer_prepare", tunable: bool = False
) -> ca.Function:
    """(p, v, pd, pd_dot, pdd (3 Np), sigma_p, sigma_p0) -> (pvec, z_lemma, relaxed (1.0 or 0.0),
    u_p, e_p, e_v, s_p) at an outer step: pd, pd_dot the reference at the step, pdd p_ddot_d at
    the start of each interval of the horizon."""
    lay = Layout(cfg.mpc.Np)
    p, v, pd, pd_dot = (ca.SX.sym(n, 3) for n in ("p", "v", "pd", "pd_dot"))
    pdd = ca.SX.sym("pdd", 3 * lay.Np)
    sigma_p, sigma_p0 = ca.SX.sym("sigma_p"), ca.SX.sym("sigma_p0", 3)
    t, extra, extra_names = _tunable(cfg, tunable)
    e_p = p - pd
    e_v = v - pd_dot
    s_p = cfg.gains.lambda_p * e_p + e_v  # (10)
    pvec, z_lemma, relaxed, u_p = prepare_expressions(cfg, t, e_p, e_v, sigma_p, sigma_p0, pdd)
    return ca.Function(
        name,
        [p, v, pd, pd_dot, pdd, sigma_p, sigma_p0, *extra],
        [pvec, z_lemma, relaxed, u_p, e_p, e_v, s_p],
        ["p", "v", "pd", "pd_dot", "pdd", "sigma_p", "sigma_p0", *extra_names],
        ["pvec", "z_lemma", "relaxed", "u_p", "e_p", "e_v", "s_p"],
    )


def shift_indices(Np: int) -> tuple[list[int], list[int]]:
    """Where each entry of the shifted (z, lam_g) comes from: interval j takes j + 1's values, the
    last one is repeated (LyapunovMPC's warm start)."""
    lay = Layout(Np)
    qi = [min(j + 1, Np - 1) for j in range(Np)]
    z_idx = [NQ * qi[j] + i for j in range(Np) for i in range(NQ)] + [lay.u_T(j) for j in qi]
    return z_idx, [*qi, Np]


def warm_shift_function(cfg: ControllerConfig, name: str = "quadftc_warm_shift") -> ca.Function:
    """(z, lam_g, lam_x) of the last solution -> (z0, lam_g0, lam_x0) of the next solve's first
    attempt: shifted by one interval, the attitude bounds' multipliers zeroed."""
    lay = Layout(cfg.mpc.Np)
    z, lam_g, lam_x = ca.SX.sym("z", lay.nz), ca.SX.sym("lam_g", lay.ng), ca.SX.sym("lam_x", lay.nz)
    z_idx, g_idx = shift_indices(lay.Np)
    lx = [lam_x[i] for i in z_idx]
    for i in range(lay.nq):
        lx[i] = ca.SX(0.0)
    return ca.Function(
        name,
        [z, lam_g, lam_x],
        [ca.vertcat(*[z[i] for i in z_idx]), ca.vertcat(*[lam_g[i] for i in g_idx]), ca.vertcat(*lx)],
        ["z", "lam_g", "lam_x"],
        ["z0", "lam_g0", "lam_x0"],
    )


def _contraction(cfg: ControllerConfig, lay: Layout, z: ca.SX, pvec: ca.SX) -> ca.SX:
    """Left minus right-hand side of the scaled (18e) at z, as LyapunovMPC.contraction."""
    gvec = ca.DM([0.0, 0.0, cfg.params.g])
    q0, uT0 = z[lay.q(0)], z[lay.u_T(0)]
    a0 = -gvec + _thrust_direction(q0) * (uT0 / pvec[lay.sigma_p]) + pvec[lay.sigma_p0] - pvec[lay.pdd(0)]
    return ca.dot(pvec[lay.s_hat], cfg.gains.lambda_p * pvec[lay.e_v] + a0) - pvec[lay.rhs]


def check_function(cfg: ControllerConfig, name: str = "quadftc_mpc_check", tunable: bool = False) -> ca.Function:
    """(z, pvec) -> (violation, contraction): the largest violation of (18d), (18e) at z (inf if z
    is not finite), and the left minus right-hand side of the scaled (18e)."""
    lay = Layout(cfg.mpc.Np)
    z, pvec = ca.SX.sym("z", lay.nz), ca.SX.sym("pvec", lay.n_p)
    t, extra, extra_names = _tunable(cfg, tunable)
    mg = cfg.params.hover_thrust
    q_sq = [ca.dot(z[lay.q(j)], z[lay.q(j)]) for j in range(lay.Np)]
    v_q = ca.sqrt(ca.mmax(ca.vertcat(*q_sq))) - t.q_bar
    v_T = ca.mmax(ca.fabs(z[lay.thrusts] - mg)) - t.uT_halfwidth
    contraction = _contraction(cfg, lay, z, pvec)
    violation = ca.fmax(ca.fmax(ca.fmax(v_q, v_T), contraction), 0.0)
    finite = ca.SX(1)
    for i in range(lay.nz):  # |x| < inf is false for NaN and inf only (x - x == 0 folds to true)
        finite = ca.logic_and(finite, ca.fabs(z[i]) < np.inf)
    violation = ca.if_else(finite, violation, np.inf)
    return ca.Function(
        name, [z, pvec, *extra], [violation, contraction], ["z", "pvec", *extra_names], ["violation", "contraction"]
    )


def outer_finish_function(
    cfg: ControllerConfig, name: str = "quadftc_outer_finish", tunable: bool = False
) -> ca.Function:
    """(z applied, s_p, sigma_p, sigma_p0, relaxed) -> (q_r, u_T, sigma_p_next, sigma_p0_next):
    the first interval of z applied (19) and the estimates of the next outer step by (17), the
    rates at ko held over N Delta."""
    lay = Layout(cfg.mpc.Np)
    z, s_p, sigma_p0 = ca.SX.sym("z", lay.nz), ca.SX.sym("s_p", 3), ca.SX.sym("sigma_p0", 3)
    sigma_p, relaxed = ca.SX.sym("sigma_p"), ca.SX.sym("relaxed")
    t, extra, extra_names = _tunable(cfg, tunable)
    q_r, u_T = z[lay.q(0)], z[lay.u_T(0)]
    kp, kp0, _, _ = t.kappa
    if t.symbolic:  # CHOICE: hold the estimates while saturated
        hold = ca.logic_and(t.anti_windup != 0.0, relaxed != 0.0)
    else:
        hold = relaxed != 0.0 if t.anti_windup else ca.SX(0)
    kp_used = ca.if_else(hold, 0.0, kp)
    kp0_used = ca.if_else(hold, 0.0, kp0)
    rate_p = -kp_used / sigma_p * u_T * ca.dot(s_p, _thrust_direction(q_r))  # (17a)
    rate_p0 = kp0_used * s_p  # (17b)
    h = cfg.outer_period
    sigma_p_next = ca.fmax(sigma_p + h * rate_p, cfg.estimate_floor * cfg.params.m)  # CHOICE: floor
    sigma_p0_next = sigma_p0 + h * rate_p0
    return ca.Function(
        name,
        [z, s_p, sigma_p, sigma_p0, relaxed, *extra],
        [q_r, u_T, sigma_p_next, sigma_p0_next],
        ["z", "s_p", "sigma_p", "sigma_p0", "relaxed", *extra_names],
        ["q_r", "u_T", "sigma_p_next", "sigma_p0_next"],
    )


def cost_function(cfg: ControllerConfig, name: str = "quadftc_mpc_cost") -> ca.Function:
    """(z, pvec) -> f, the cost (18a) of the NLP at z."""
    lay = Layout(cfg.mpc.Np)
    z, pvec = ca.SX.sym("z", lay.nz), ca.SX.sym("pvec", lay.n_p)
    f, _ = nlp_expressions(cfg, z, pvec)
    return ca.Function(name, [z, pvec], [f], ["z", "pvec"], ["f"])
