"""The MPC's preparation of one solve (LyapunovMPC.prepare) as one CasADi function, the source a
C code generator works from, beside the inner loop's (quadftc.control.inner_casadi).

`prepare_function(cfg)` maps (e_p, e_v, sigma_p, sigma_p0, p_ddot_d over the horizon) to the
NLP's parameter vector, the Lemma-1 decision vector (21), whether (18e) was relaxed, and u_p of
(12), with the formulas of LyapunovMPC.prepare (the reference) in the same order: s_p (10), u_p
(12), the Lemma-1 point (21) and its projection onto Omega_q x Omega_T, the relaxed right-hand side
of (18e). The configuration's gains and bounds are folded in as constants.
"""

from __future__ import annotations

import casadi as ca

from quadftc.control.casadi_tunable import Tunable
from quadftc.control.config import ControllerConfig
from quadftc.control.mpc.layout import Layout


def _thrust_direction(q: ca.SX) -> ca.SX:
    """r(q) of (1a), as quadftc.control.geometry.thrust_direction."""
    sf, cf = ca.sin(q[0]), ca.cos(q[0])
    st, ct = ca.sin(q[1]), ca.cos(q[1])
    sp, cp = ca.sin(q[2]), ca.cos(q[2])
    return ca.vertcat(st * cp * cf + sp * sf, st * sp * cf - cp * sf, ct * cf)


def _lemma1(u_p: ca.SX, psi0: float) -> tuple[ca.SX, ca.SX]:
    """(21a)-(21b) as quadftc.control.geometry.lemma1_attitude, u_p = 0 included."""
    n = ca.sqrt(ca.dot(u_p, u_p))
    zero = n == 0.0
    safe = ca.if_else(zero, 1.0, n)
    s, c = ca.sin(psi0), ca.cos(psi0)
    arg = (u_p[0] * s - u_p[1] * c) / safe
    phi0 = ca.asin(ca.fmin(1.0, ca.fmax(-1.0, arg)))
    theta0 = ca.atan2(u_p[0] * c + u_p[1] * s, u_p[2])
    q0 = ca.if_else(zero, ca.vertcat(0.0, 0.0, psi0), ca.vertcat(phi0, theta0, psi0))
    u0T = ca.if_else(zero, 0.0, ca.dot(u_p, _thrust_direction(q0)))
    return q0, u0T


def prepare_function(cfg: ControllerConfig, name: str = "quadftc_mpc_prepare", tunable: bool = False) -> ca.Function:
    """(e_p, e_v, sigma_p, sigma_p0, pdd (3 Np, interval by interval)) -> (pvec, z_lemma, relaxed
    (1.0 or 0.0), u_p). With `tunable`, a last input `config` (quadftc.control.casadi_tunable)
    replaces the folded c_p and bounds."""
    lay = Layout(cfg.mpc.Np)
    t, config = Tunable.symbols() if tunable else (Tunable.constants(cfg), None)
    e_p, e_v, sigma_p0 = ca.SX.sym("e_p", 3), ca.SX.sym("e_v", 3), ca.SX.sym("sigma_p0", 3)
    sigma_p = ca.SX.sym("sigma_p")
    pdd = ca.SX.sym("pdd", 3 * lay.Np)
    outs = prepare_expressions(cfg, t, e_p, e_v, sigma_p, sigma_p0, pdd)
    extra = [config] if config is not None else []
    return ca.Function(
        name,
        [e_p, e_v, sigma_p, sigma_p0, pdd, *extra],
        list(outs),
        ["e_p", "e_v", "sigma_p", "sigma_p0", "pdd", *(["config"] if extra else [])],
        ["pvec", "z_lemma", "relaxed", "u_p"],
    )


def prepare_expressions(
    cfg: ControllerConfig, t: Tunable, e_p: ca.SX, e_v: ca.SX, sigma_p: ca.SX, sigma_p0: ca.SX, pdd: ca.SX
) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX]:
    """(pvec, z_lemma, relaxed, u_p) of LyapunovMPC.prepare, c_p and the bounds from `t`."""
    lay = Layout(cfg.mpc.Np)
    gn = cfg.gains
    pdd0 = pdd[0:3]
    gvec = ca.DM([0.0, 0.0, cfg.params.g])
    c_p, q_bar = t.c_p, t.q_bar

    s_p = gn.lambda_p * e_p + e_v  # (10)
    ns = ca.sqrt(ca.dot(s_p, s_p))
    s_hat = ca.if_else(ns > 0.0, s_p / ca.if_else(ns > 0.0, ns, 1.0), ca.DM.zeros(3))
    u_p = sigma_p * (-c_p * s_p - gn.lambda_p * e_v + gvec - sigma_p0 + pdd0)  # (12)
    q0, u0T = _lemma1(u_p, cfg.psi0)
    nq = ca.sqrt(ca.dot(q0, q0))
    q_projected = nq > q_bar
    q_proj = ca.if_else(q_projected, q0 * (q_bar / ca.if_else(q_projected, nq, 1.0)), q0)  # (4), radial
    bounds = t.bound_values(cfg.params.hover_thrust)
    u_T_min, u_T_max = bounds[0], bounds[1]
    u_proj = ca.fmin(ca.fmax(u0T, u_T_min), u_T_max)
    relaxed = ca.logic_or(q_projected, u_proj != u0T)
    rhs = -c_p * ns  # (18e), scaled by 1/||s_p||
    a0 = -gvec + _thrust_direction(q_proj) * (u_proj / sigma_p) + sigma_p0 - pdd0
    rhs = ca.if_else(relaxed, ca.fmax(rhs, ca.dot(s_hat, gn.lambda_p * e_v + a0)), rhs)  # CHOICE: relaxed (18e)

    pvec = ca.vertcat(e_p, e_v, sigma_p, sigma_p0, s_hat, rhs, pdd, *bounds)
    z = [ca.SX(0.0)] * lay.nz
    for i in range(3):
        z[lay.q(0).start + i] = q_proj[i]
    for j in range(lay.Np):
        z[lay.u_T(j)] = ca.SX(cfg.params.hover_thrust)
    z[lay.u_T(0)] = u_proj
    return pvec, ca.vertcat(*z), ca.if_else(relaxed, 1.0, 0.0), u_p
