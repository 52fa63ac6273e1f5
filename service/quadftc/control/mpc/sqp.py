"""The fast solver: an SQP on the NLP of nlp.py, all `max_iter` iterations unrolled into one
CasADi function (z0, p, lam_g0, lam_x0) -> (z, lam_g, lam_x, iter, pr, du, f), each iteration
held through a Switch once converged (so later iterations cost nothing).

Each iteration: the Hessian of the Lagrangian (exact where positive definite, else shifted by
the least delta I of MPCConfig.hessian_shifts that makes it so, else Gauss-Newton), the QP by
CasADi's active-set qrqp warm-started with the current multipliers, then a backtracking line
search on the l1 merit function f + nu ||viol||_1 (Armijo, step 1, 1/2, ..., the first
acceptable one taken; the last is taken if none is), and the KKT residuals at the new iterate.

What is not needed is not evaluated: a Hessian rung only when every earlier one failed, a
line-search candidate only when every longer step failed (both through Switches), the KKT
residuals and the QP data once per iterate, together (carried to the next iteration and to the
outputs). The results are those of
evaluating everything and picking with if_else, bit for bit (see _plus_zero).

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


def _hessian_rungs(cfg: ControllerConfig, z: Expr, p: Expr, lam_g: Expr, f: Expr, g: Expr) -> list[ca.Function]:
    """The Hessians each QP may use, tried in turn: exact if positive definite, else the least
    shift delta I from the ladder that makes it so (Levenberg-Marquardt-like), else Gauss-Newton.
    Rungs: first (z, p, lam_g) -> (exact H, 1 if accepted); then per shift H -> (H + delta I, 1
    if accepted); last (z, p, lam_g) -> Gauss-Newton (always accepted). Separate functions, so
    that a rung runs only when every earlier one failed (see _hessian_selector)."""
    m = cfg.mpc
    gn = ca.Function("mpc_hess_gn", [z, p, lam_g], [gauss_newton_hessian(cfg, z, p, lam_g)])
    if m.hessian != "exact":
        return [gn]
    h_ex, _ = ca.hessian(f + ca.dot(lam_g, g), z)
    rungs = [ca.Function("mpc_hess_exact", [z, p, lam_g], [h_ex, positive_definite(h_ex, 1e-10)])]
    h = ca.SX.sym("h", h_ex.sparsity())
    for i, delta in enumerate(m.hessian_shifts):
        shifted = h + delta * ca.SX.eye(z.shape[0])
        rungs.append(ca.Function(f"mpc_hess_shift_{i}", [h], [shifted, positive_definite(shifted, 1e-10)]))
    return [*rungs, gn]


def _plus_zero(sp: ca.Sparsity) -> ca.Function:
    """(x, zero) -> x + zero, called with zero = 0 (a -0 entry becomes +0, all else unchanged; as
    an argument the zero cannot be folded away): what picking a rung by if_else, (c ? a : 0) +
    (c ? 0 : b), gives, so the QP sees the same bits as when every rung was evaluated and the first
    accepted one picked that way."""
    x, zero = ca.SX.sym("x", sp), ca.SX.sym("zero")
    return ca.Function("mpc_plus_zero", [x, zero], [x + zero])


def _hessian_selector(rungs: list[ca.Function]) -> ca.Function:
    """(z, p, lam_g) -> the first accepted rung's matrix, a rung evaluated only if every earlier
    one failed (a Switch per rung: the exact Hessian is almost always positive definite)."""
    gn = rungs[-1]
    z, p, lam_g = (ca.MX.sym(name, gn.sparsity_in(i)) for i, name in enumerate(("z", "p", "lam_g")))
    if len(rungs) == 1:  # Gauss-Newton only: taken as it is
        return ca.Function("mpc_hess", [z, p, lam_g], [gn(z, p, lam_g)])
    sp = gn.sparsity_out(0)
    if not all(r.sparsity_out(0) == sp for r in rungs):
        raise ValueError("the Hessian rungs must share one sparsity (the QP is built for it)")
    h_ex = ca.MX.sym("h_ex", sp)
    args = [z, p, lam_g, h_ex]  # what the rungs after the exact one read
    chosen = ca.Function("mpc_hess_from_gn", args, [gn(z, p, lam_g)])
    for i in reversed(range(1, len(rungs) - 1)):
        h, ok = rungs[i](h_ex)
        chosen = ca.Function(f"mpc_hess_from_{i}", args, [_pick(f"{i}", args, h, ok, chosen, pass_h=False)])
    h, ok = rungs[0](z, p, lam_g)
    exact = _pick("0", [z, p, lam_g], h, ok, chosen, pass_h=True)  # the later rungs shift h
    return ca.Function("mpc_hess", [z, p, lam_g], [_plus_zero(sp)(exact, 0)])


def _pick(name: str, args: list[ca.MX], h: ca.MX, ok: ca.MX, after: ca.Function, pass_h: bool) -> ca.MX:
    """h if ok, else after(*args) (after(*args, h) with pass_h), evaluated only then: a Switch
    on ok (index 0: rejected)."""
    h_sym = ca.MX.sym("h", h.sparsity())
    inputs = [*args, h_sym]
    later_args = inputs if pass_h else args
    keep = ca.Function(f"mpc_hess_keep_{name}", inputs, [h_sym])
    later = ca.Function(f"mpc_hess_later_{name}", inputs, [after(*later_args)])
    return ca.Function.conditional(f"mpc_hess_pick_{name}", [later], keep)(ok, *args, h)


def _kkt_function(
    lay: Layout, z: Expr, p: Expr, lam_g: Expr, lam_x: Expr, f: Expr, g: Expr, grad_f: Expr, jac_g: Expr
) -> ca.Function:
    """(z, p, lam_g, lam_x) -> (primal infeasibility, dual residual, f, grad f, g, jac g, l1
    infeasibility): the KKT residuals at an iterate and the QP data of the iteration that starts
    from it. The dual residual is the largest of stationarity (relative to the gradient),
    complementarity and the sign of the multipliers (g has upper bounds only)."""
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
    l1 = ca.sum1(ca.fmax(0, g - ubg))  # the box on the thrusts is kept exactly by every QP step
    du_all = ca.fmax(du, ca.fmax(comp, bad_sign))
    return ca.Function("mpc_kkt", [z, p, lam_g, lam_x], [pr, du_all, f, grad_f, g, jac_g, l1])


def _symbolic_parts(cfg: ControllerConfig, lay: Layout) -> tuple[ca.Function, ca.Function, ca.Function]:
    """The functions an iteration calls: the Hessian (a selector over the ladder), the l1 merit,
    and the KKT residuals with the QP data (see _kkt_function)."""
    z = ca.SX.sym("z", lay.nz)
    p = ca.SX.sym("p", lay.n_p)
    lam_g = ca.SX.sym("lam_g", lay.ng)
    lam_x = ca.SX.sym("lam_x", lay.nz)
    f, g = nlp_expressions(cfg, z, p)
    hess = _hessian_selector(_hessian_rungs(cfg, z, p, lam_g, f, g))
    _, _, _, ubg = bound_expressions(lay, p)
    merit = ca.Function("mpc_merit", [z, p], [f, ca.sum1(ca.fmax(0, g - ubg))])
    kkt = _kkt_function(lay, z, p, lam_g, lam_x, f, g, ca.gradient(f, z), ca.jacobian(g, z))
    return hess, merit, kkt


def _qp_solver(m: MPCConfig, hess: ca.Function, kkt: ca.Function) -> ca.Function:
    return ca.conic(
        "mpc_qp",
        "qrqp",
        {"h": hess.sparsity_out(0), "a": kkt.sparsity_out(5)},
        {
            "print_iter": False,
            "print_header": False,
            "print_info": False,
            "error_on_fail": False,
            "max_iter": m.qp_max_iter,
        },
    )


def _mx_symbols(lay: Layout, kkt: ca.Function) -> tuple[ca.MX, ...]:
    """(z, p, lam_g, lam_x, iteration count, merit penalty nu) and what kkt returns at z (pr, du,
    f, grad f, g, jac g, l1: evaluated once, where the iterate was made) as MX symbols."""
    point = tuple(ca.MX.sym(kkt.name_out(i), kkt.sparsity_out(i)) for i in range(kkt.n_out()))
    return (
        ca.MX.sym("z", lay.nz),
        ca.MX.sym("p", lay.n_p),
        ca.MX.sym("lam_g", lay.ng),
        ca.MX.sym("lam_x", lay.nz),
        ca.MX.sym("it"),
        ca.MX.sym("nu"),
        *point,
    )


def _iteration(m: MPCConfig, lay: Layout, hess: ca.Function, merit: ca.Function, kkt: ca.Function) -> ca.Function:
    """One SQP iteration as a Switch on `done`: index 0 steps (QP, line search), 1 holds. The
    state is (z, lam_g, lam_x, it, nu, kkt at z)."""
    syms = _mx_symbols(lay, kkt)
    Z, P, LG, LX, IT, NU = syms[:6]
    _, _, F, gf, G, JG, L1 = syms[6:]
    lbx, ubx, lbg, ubg = bound_expressions(lay, P)
    sol = _qp_solver(m, hess, kkt)(
        h=hess(Z, P, LG), g=gf, a=JG, lba=lbg - G, uba=ubg - G, lbx=lbx - Z, ubx=ubx - Z, lam_x0=LX, lam_a0=LG
    )
    dz, lg_qp, lx_qp = sol["x"], sol["lam_a"], sol["lam_x"]
    nu = ca.fmax(NU, 1.01 * ca.fmax(ca.norm_inf(lg_qp), ca.norm_inf(lx_qp)))
    phi0 = F + nu * L1
    slope = ca.dot(gf, dz) - nu * L1  # directional derivative bound of the l1 merit
    t = _line_search(m, lay, merit)(Z, P, dz, nu, phi0, slope)
    Zn = Z + t * dz
    LGn = (1 - t) * LG + t * lg_qp
    LXn = (1 - t) * LX + t * lx_qp
    step = ca.Function("mpc_sqp_step", list(syms), [Zn, LGn, LXn, IT + 1, nu, *kkt(Zn, P, LGn, LXn)])
    hold = ca.Function("mpc_sqp_hold", list(syms), [Z, LG, LX, IT, NU, *syms[6:]])
    return ca.Function.conditional("mpc_sqp_iter", [step], hold)


def _line_search(m: MPCConfig, lay: Layout, merit: ca.Function) -> ca.Function:
    """(z, p, dz, nu, phi0, slope) -> the step length: the first of 1, 1/2, ... with Armijo
    decrease of the l1 merit, else the last candidate. A Switch per candidate: the merit is
    evaluated at a candidate only if every longer step failed, and never at the last one (taken
    either way)."""
    z, p, dz = ca.MX.sym("z", lay.nz), ca.MX.sym("p", lay.n_p), ca.MX.sym("dz", lay.nz)
    nu, phi0, slope = ca.MX.sym("nu"), ca.MX.sym("phi0"), ca.MX.sym("slope")
    args = [z, p, dz, nu, phi0, slope]
    last = m.line_search_steps - 1
    t_from = ca.Function(f"mpc_ls_from_{last}", args, [ca.MX(2.0**-last)])
    for k in reversed(range(last)):
        tk = 2.0**-k
        fk, l1k = merit(z + tk * dz, p)
        accept = fk + nu * l1k <= phi0 + 1e-4 * tk * slope
        # Switch index accept: 0 tries the shorter steps, 1 takes this one
        take = ca.Function(f"mpc_ls_take_{k}", args, [ca.MX(tk)])
        pick = ca.Function.conditional(f"mpc_ls_pick_{k}", [t_from], take)
        t_from = ca.Function(f"mpc_ls_from_{k}", args, [pick(accept, *args)])
    return t_from


def _unroll(m: MPCConfig, lay: Layout, iteration: ca.Function, kkt: ca.Function) -> ca.Function:
    """`max_iter` iterations in sequence, each one holding once the KKT residuals are <= tol."""
    Z, P, LG, LX = _mx_symbols(lay, kkt)[:4]
    tol = m.tol
    point = kkt(Z, P, LG, LX)
    done = ca.logic_and(point[0] <= tol, point[1] <= tol)
    state: list[ca.MX] = [Z, LG, LX, ca.MX(0), ca.MX(0), *point]
    for _ in range(m.max_iter):
        state = list(iteration(done, state[0], P, *state[1:]))
        done = ca.logic_or(done, ca.logic_and(state[5] <= tol, state[6] <= tol))
    zf, lgf, lxf, itf, _, prf, duf, ff = state[:8]
    return ca.Function(
        "quadftc_mpc_sqp",
        [Z, P, LG, LX],
        [zf, lgf, lxf, itf, prf, duf, ff],
        ["z0", "p", "lam_g0", "lam_x0"],
        ["z", "lam_g", "lam_x", "iter", "pr", "du", "f"],
    )


def sqp_function(cfg: ControllerConfig) -> ca.Function:
    """The whole SQP for `cfg` as one CasADi function (see the module docstring)."""
    lay = Layout(cfg.mpc.Np)
    hess, merit, kkt = _symbolic_parts(cfg, lay)
    return _unroll(cfg.mpc, lay, _iteration(cfg.mpc, lay, hess, merit, kkt), kkt)
