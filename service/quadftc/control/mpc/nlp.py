"""The NLP (18) symbolically, for symbols z and p laid out as in layout.Layout: the cost (18a) as
a sum of squares, the constraints (18d), (18e), and the bounds, both as numbers (for IPOPT and
the checks) and as expressions in p (for the generated SQP). Works with SX, MX and Opti
variables."""

from __future__ import annotations

import math
from typing import Any

import casadi as ca
import numpy as np

from quadftc.control.config import ControllerConfig
from quadftc.control.mpc.layout import Layout

Expr = Any  # a CasADi SX or MX expression, or an Opti variable: the NLP is written once for all


def thrust_direction_sym(q: Expr) -> Expr:
    """r(q) of (1), the body z axis in the inertial frame, for a symbolic attitude q."""
    phi, th, psi = q[0], q[1], q[2]
    return ca.vertcat(
        ca.sin(th) * ca.cos(psi) * ca.cos(phi) + ca.sin(psi) * ca.sin(phi),
        ca.sin(th) * ca.sin(psi) * ca.cos(phi) - ca.cos(psi) * ca.sin(phi),
        ca.cos(th) * ca.cos(phi),
    )


def _acceleration(cfg: ControllerConfig, lay: Layout, z: Expr, p: Expr, j: int) -> Expr:
    """The predicted error acceleration over interval j (18b), constant within it."""
    gvec = ca.DM([0.0, 0.0, cfg.params.g])
    return -gvec + thrust_direction_sym(z[lay.q(j)]) * z[lay.u_T(j)] / p[lay.sigma_p] + p[lay.sigma_p0] - p[lay.pdd(j)]


def residuals(cfg: ControllerConfig, z: Expr, p: Expr) -> Expr:
    """The cost (18a) as a sum of squares: the weighted s_p at the quadrature points of each
    interval, then sqrt(N Delta) Rq^(1/2) q_j and sqrt(N Delta RT) (u_T,j - m g), along the
    prediction (18b) integrated exactly per interval from (18c)."""
    lay = Layout(cfg.mpc.Np)
    h = cfg.outer_period
    lp = cfg.gains.lambda_p
    mg = cfg.params.hover_thrust
    sq, sr = np.sqrt(np.asarray(cfg.mpc.Q)), np.sqrt(np.asarray(cfg.mpc.Rq))
    e_p, e_v = p[lay.e_p], p[lay.e_v]  # (18c)
    x, w = np.polynomial.legendre.leggauss(cfg.mpc.quad_points)
    taus, weights = (x + 1.0) * h / 2.0, w * h / 2.0
    res = []
    for j in range(lay.Np):
        qj = z[lay.q(j)]
        uT = z[lay.u_T(j)]
        a = _acceleration(cfg, lay, z, p, j)  # (18b)
        for tau, wq in zip(taus, weights):
            s = lp * (e_p + e_v * tau + 0.5 * a * tau**2) + e_v + a * tau  # s_p = lp e_p + e_v
            res.append(math.sqrt(wq) * sq * s)  # int ||s_p||_Q^2 dt        (18a)
        res.append(math.sqrt(h) * sr * qj)  # N Delta q_j^T Rq q_j            (18a)
        res.append(math.sqrt(h * cfg.mpc.RT) * (uT - mg))  # N Delta RT (u_T - m g)^2
        e_p = e_p + e_v * h + 0.5 * a * h**2  # (18b) exact over the interval
        e_v = e_v + a * h
    return ca.vertcat(*res)


def nlp_expressions(cfg: ControllerConfig, z: Expr, p: Expr) -> tuple[Expr, Expr]:
    """Cost (18a) and constraints g(z, p) <= ub (18d, 18e) for symbols z (nz) and p (n_p)."""
    lay = Layout(cfg.mpc.Np)
    cost = ca.sumsqr(residuals(cfg, z, p))  # (18a)
    g = [ca.dot(z[lay.q(j)], z[lay.q(j)]) for j in range(lay.Np)]  # (18d) ||q_j||^2
    a0 = _acceleration(cfg, lay, z, p, 0)
    # (18e) CHOICE (docs/paper-notes.md): at ko only; scaled by 1/||s_p||
    g.append(ca.dot(p[lay.s_hat], cfg.gains.lambda_p * p[lay.e_v] + a0) - p[lay.rhs])
    return cost, ca.vertcat(*g)


def bound_values(cfg: ControllerConfig) -> np.ndarray:
    """(u_T_min, u_T_max, q_bar^2): the bounds slice of the parameter vector."""
    mg, hw = cfg.params.hover_thrust, cfg.bounds.uT_halfwidth
    return np.array([mg - hw, mg + hw, cfg.bounds.q_bar**2])


def bound_vectors(cfg: ControllerConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """lbx <= z <= ubx and lbg <= g(z, p) <= ubg as numbers: only the thrusts are boxed (6a), and
    g has upper bounds only (18d, 18e)."""
    lay = Layout(cfg.mpc.Np)
    lo, hi, q_bar_sq = bound_values(cfg)
    lbx = np.concatenate([np.full(lay.nq, -np.inf), np.full(lay.Np, lo)])
    ubx = np.concatenate([np.full(lay.nq, np.inf), np.full(lay.Np, hi)])
    lbg = np.full(lay.ng, -np.inf)
    ubg = np.concatenate([np.full(lay.Np, q_bar_sq), [0.0]])
    return lbx, ubx, lbg, ubg


def thrust_bounds(lay: Layout, p: Expr) -> tuple[Expr, Expr]:
    """The thrust box (lower, upper) as expressions in p (Np entries each)."""
    return ca.repmat(p[lay.u_T_min], lay.Np, 1), ca.repmat(p[lay.u_T_max], lay.Np, 1)


def bound_expressions(lay: Layout, p: Expr) -> tuple[Expr, Expr, Expr, Expr]:
    """(lbx, ubx, lbg, ubg) of bound_vectors as expressions in p (SX or MX): the infinite and
    zero entries stay constants, so the generated code folds them exactly as before they were
    parameters, and the finite ones are read from p."""
    lo, hi = thrust_bounds(lay, p)
    inf_q = ca.DM.inf(lay.nq)
    lbx = ca.vertcat(-inf_q, lo)
    ubx = ca.vertcat(inf_q, hi)
    lbg = -ca.DM.inf(lay.ng)
    ubg = ca.vertcat(ca.repmat(p[lay.q_bar_sq], lay.Np, 1), ca.DM(0.0))
    return lbx, ubx, lbg, ubg
