"""The fast solver: an SQP on the NLP of nlp.py, all `max_iter` iterations unrolled into one
CasADi function (z0, p, lam_g0, lam_x0) -> (z, lam_g, lam_x, iter, pr, du, f), each iteration
held through a Switch once converged (so later iterations cost nothing).

Each iteration: the Hessian of the Lagrangian (exact where positive definite, else shifted by
the least delta I of MPCConfig.hessian_shifts that makes it so, else Gauss-Newton), the QP by
CasADi's active-set qrqp warm-started with the current multipliers, then a backtracking line
search on the l1 merit function f + nu ||viol||_1 (Armijo, step 1, 1/2, ..., all candidates
evaluated and the first acceptable one taken; the last is taken if none is).

The function is pure symbolic construction: whoever runs it decides whether to generate C for it
(see backend.Solvers).
"""

from __future__ import annotations

import casadi as ca

from quadftc.control.config import ControllerConfig, MPCConfig
from quadftc.control.mpc.layout import NQ, Layout
from quadftc.control.mpc.nlp import Expr, bound_expressions, nlp_expressions, residuals, thrust_bounds


def gauss_newton_hessian(cfg: ControllerConfig, z: Expr, p: Expr, lam_g: Expr) -> Expr:
    """CHOICE (numerics, not the paper): the Gauss-Newton Hessian 2 J_r^T J_r of the
    least-squares cost (18a) plus the exact curvature 2 lam_j I of the convex bounds
    ||q_j||^2 <= q_bar^2, i.e. the Hessian of the Lagrangian without the residuals' curvature and
    without that of (18e). Positive definite by construction (the R_q, R_T terms): the last
    resort where even the shifted exact Hessian is not."""
    jr = ca.jacobian(residuals(cfg, z, p), z)
    Np = cfg.mpc.Np
    curv = ca.vertcat(*[ca.fmax(0, lam_g[j]) * ca.DM.ones(NQ) for j in range(Np)], ca.DM.zeros(Np))
    return 2 * ca.mtimes(jr.T, jr) + 2 * ca.diag(curv)


def positive_definite(H: Expr, margin: float) -> Expr:
    """1 if the symmetric matrix H (SX) is positive definite with pivots >= margin, else 0:
    an LDL^T factorisation without pivoting, unrolled (n^3/6 operations)."""
    n = H.shape[0]
    L: list[list[Expr]] = [[None] * n for _ in range(n)]
    d: list[Expr] = [None] * n
    ok: Expr = 1
    for j in range(n):
        dj = H[j, j] - sum(L[j][k] ** 2 * d[k] for k in range(j)) if j else H[j, j]
        d[j] = dj
        ok = ca.logic_and(ok, dj >= margin)
        safe = ca.if_else(dj >= margin, dj, 1.0)
        for i in range(j + 1, n):
            lij = H[i, j] - sum(L[i][k] * L[j][k] * d[k] for k in range(j)) if j else H[i, j]
            L[i][j] = lij / safe
    return ok


def _hessian(cfg: ControllerConfig, z: Expr, p: Expr, lam_g: Expr, f: Expr, g: Expr) -> Expr:
    """The Hessian each QP uses: exact if positive definite, else the least shift delta I from
    the ladder that makes it so (Levenberg-Marquardt-like), else Gauss-Newton."""
    m = cfg.mpc
    h_gn = gauss_newton_hessian(cfg, z, p, lam_g)
    if m.hessian != "exact":
        return h_gn
    h_ex, _ = ca.hessian(f + ca.dot(lam_g, g), z)
    hess = h_gn
    for delta in reversed((0.0,) + tuple(m.hessian_shifts)):
        shifted = h_ex + delta * ca.SX.eye(z.shape[0]) if delta else h_ex
        hess = ca.if_else(positive_definite(shifted, 1e-10), shifted, hess)
    return hess


def _kkt_function(
    lay: Layout, z: Expr, p: Expr, lam_g: Expr, lam_x: Expr, f: Expr, g: Expr, grad_f: Expr, jac_g: Expr
) -> ca.Function:
    """(z, p, lam_g, lam_x) -> (primal infeasibility, dual residual, f). The dual residual is the
    largest of stationarity (relative to the gradient), complementarity and the sign of the
    multipliers (g has upper bounds only)."""
    lbx, ubx, _, ubg = bound_expressions(lay, p)
    pr = ca.norm_inf(ca.vertcat(ca.fmax(0, g - ubg), ca.fmax(0, lbx - z), ca.fmax(0, z - ubx)))
    du = ca.norm_inf(grad_f + ca.mtimes(jac_g.T, lam_g) + lam_x) / ca.fmax(1.0, ca.norm_inf(grad_f))
    # complementarity only where a bound exists (the thrusts): elsewhere the bound is z itself
    lo, hi = thrust_bounds(lay, p)
    finite_ub = ca.vertcat(z[: lay.nq], hi)
    finite_lb = ca.vertcat(z[: lay.nq], lo)
    comp = ca.norm_inf(
        ca.vertcat(
            lam_g * ca.fmin(0, g - ubg),
            ca.fmax(0, lam_x) * (finite_ub - z),
            ca.fmin(0, lam_x) * (z - finite_lb),
        )
    )
    bad_sign = ca.norm_inf(ca.fmin(0, lam_g))
    return ca.Function("mpc_kkt", [z, p, lam_g, lam_x], [pr, ca.fmax(du, ca.fmax(comp, bad_sign)), f])


def _symbolic_parts(cfg: ControllerConfig, lay: Layout) -> tuple[ca.Function, ca.Function, ca.Function]:
    """The SX functions an iteration calls: QP data, l1 merit and KKT residuals."""
    z = ca.SX.sym("z", lay.nz)
    p = ca.SX.sym("p", lay.n_p)
    lam_g = ca.SX.sym("lam_g", lay.ng)
    lam_x = ca.SX.sym("lam_x", lay.nz)
    f, g = nlp_expressions(cfg, z, p)
    grad_f = ca.gradient(f, z)
    jac_g = ca.jacobian(g, z)
    hess = _hessian(cfg, z, p, lam_g, f, g)
    qp_data = ca.Function("mpc_qp_data", [z, p, lam_g], [hess, grad_f, g, jac_g, f])
    # l1 infeasibility (the box on the thrusts is kept exactly by every QP step)
    _, _, _, ubg = bound_expressions(lay, p)
    merit = ca.Function("mpc_merit", [z, p], [f, ca.sum1(ca.fmax(0, g - ubg))])
    kkt = _kkt_function(lay, z, p, lam_g, lam_x, f, g, grad_f, jac_g)
    return qp_data, merit, kkt


def _qp_solver(m: MPCConfig, qp_data: ca.Function) -> ca.Function:
    return ca.conic(
        "mpc_qp",
        "qrqp",
        {"h": qp_data.sparsity_out(0), "a": qp_data.sparsity_out(3)},
        {
            "print_iter": False,
            "print_header": False,
            "print_info": False,
            "error_on_fail": False,
            "max_iter": m.qp_max_iter,
        },
    )


def _mx_symbols(lay: Layout) -> tuple[ca.MX, ca.MX, ca.MX, ca.MX, ca.MX, ca.MX]:
    """(z, p, lam_g, lam_x, iteration count, merit penalty nu) as MX symbols."""
    return (
        ca.MX.sym("z", lay.nz),
        ca.MX.sym("p", lay.n_p),
        ca.MX.sym("lam_g", lay.ng),
        ca.MX.sym("lam_x", lay.nz),
        ca.MX.sym("it"),
        ca.MX.sym("nu"),
    )


def _iteration(m: MPCConfig, lay: Layout, qp_data: ca.Function, merit: ca.Function, kkt: ca.Function) -> ca.Function:
    """One SQP iteration as a Switch on `done`: index 0 steps (QP, line search), 1 holds."""
    Z, P, LG, LX, IT, NU = _mx_symbols(lay)
    lbx, ubx, lbg, ubg = bound_expressions(lay, P)
    H, gf, G, JG, F = qp_data(Z, P, LG)
    sol = _qp_solver(m, qp_data)(
        h=H, g=gf, a=JG, lba=lbg - G, uba=ubg - G, lbx=lbx - Z, ubx=ubx - Z, lam_x0=LX, lam_a0=LG
    )
    dz, lg_qp, lx_qp = sol["x"], sol["lam_a"], sol["lam_x"]
    nu = ca.fmax(NU, 1.01 * ca.fmax(ca.norm_inf(lg_qp), ca.norm_inf(lx_qp)))
    t = _line_search(m, merit, Z, P, F, gf, dz, nu)
    Zn = Z + t * dz
    LGn = (1 - t) * LG + t * lg_qp
    LXn = (1 - t) * LX + t * lx_qp
    prn, dun, _ = kkt(Zn, P, LGn, LXn)
    step = ca.Function("mpc_sqp_step", [Z, P, LG, LX, IT, NU], [Zn, LGn, LXn, IT + 1, nu, prn, dun])
    hold = ca.Function("mpc_sqp_hold", [Z, P, LG, LX, IT, NU], [Z, LG, LX, IT, NU, 0, 0])
    return ca.Function.conditional("mpc_sqp_iter", [step], hold)


def _line_search(m: MPCConfig, merit: ca.Function, Z: Expr, P: Expr, F: Expr, gf: Expr, dz: Expr, nu: Expr) -> Expr:
    """The step length: the first of 1, 1/2, ... with Armijo decrease of the l1 merit, else the
    last candidate."""
    _, L1 = merit(Z, P)
    phi0 = F + nu * L1
    slope = ca.dot(gf, dz) - nu * L1  # directional derivative bound of the l1 merit
    t = ca.MX(2.0 ** -(m.line_search_steps - 1))
    for k in reversed(range(m.line_search_steps)):
        tk = 2.0**-k
        fk, l1k = merit(Z + tk * dz, P)
        t = ca.if_else(fk + nu * l1k <= phi0 + 1e-4 * tk * slope, tk, t)
    return t


def _unroll(m: MPCConfig, lay: Layout, iteration: ca.Function, kkt: ca.Function) -> ca.Function:
    """`max_iter` iterations in sequence, each one holding once the KKT residuals are <= tol."""
    Z, P, LG, LX, _, _ = _mx_symbols(lay)
    tol = m.tol
    pr0, du0, _ = kkt(Z, P, LG, LX)
    done = ca.logic_and(pr0 <= tol, du0 <= tol)
    state = (Z, LG, LX, ca.MX(0), ca.MX(0))
    for _ in range(m.max_iter):
        zk, lgk, lxk, itk, nuk, prk, duk = iteration(done, state[0], P, state[1], state[2], state[3], state[4])
        done = ca.logic_or(done, ca.logic_and(prk <= tol, duk <= tol))
        state = (zk, lgk, lxk, itk, nuk)
    prf, duf, ff = kkt(state[0], P, state[1], state[2])
    return ca.Function(
        "quadftc_mpc_sqp",
        [Z, P, LG, LX],
        [state[0], state[1], state[2], state[3], prf, duf, ff],
        ["z0", "p", "lam_g0", "lam_x0"],
        ["z", "lam_g", "lam_x", "iter", "pr", "du", "f"],
    )


def sqp_function(cfg: ControllerConfig) -> ca.Function:
    """The whole SQP for `cfg` as one CasADi function (see the module docstring)."""
    lay = Layout(cfg.mpc.Np)
    qp_data, merit, kkt = _symbolic_parts(cfg, lay)
    return _unroll(cfg.mpc, lay, _iteration(cfg.mpc, lay, qp_data, merit, kkt), kkt)
