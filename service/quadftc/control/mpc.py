"""The Lyapunov-based fault-tolerant MPC (18) with its Lemma-1 auxiliary solution (21).

Decision variables (16 for Np = 4): the piecewise-constant attitudes q_j (3 each, yaw included)
and thrusts u_T,j of the Np outer intervals, z = [q_0, ..., q_{Np-1}, u_T,0, ..., u_T,Np-1].

- Prediction (18b), integrated exactly per interval: with q_j, u_T,j and p_ddot_d held over
  interval j (CHOICE: p_ddot_d sampled from the reference at the start of each interval, which
  makes interval 0 use p_ddot_d[ko] exactly as (18e) does), the predicted error acceleration is
  constant, a_j = -g + r(q_j) u_T,j / sigma_p + sigma_p0 - p_ddot_d,j, so e_v is linear and e_p
  quadratic in time within the interval.
- Cost (18a): sum_j int ||s_p||_Q^2 dt + N Delta (q_j^T Rq q_j + RT (u_T,j - m g)^2), the integral
  by Gauss-Legendre (exact for the default 3 points).
- Bounds (18d): ||q_j||^2 <= q_bar^2, |u_T,j - m g| <= T_bar - sigma_T0_bar.
- Contractive constraint (18e) at the sampling instant only (what (20) and the proof use),
  divided by ||s_p|| for conditioning (CHOICE; an equivalence for s_p != 0, void for s_p = 0):
      s_hat^T (lambda_p e_v - g + r(q_0) u_T,0 / sigma_p + sigma_p0 - p_ddot_d[ko]) <= rhs,
      rhs = -c_p ||s_p||.
  Where the Lemma-1 point breaks (18d) (large errors), it is projected onto the bounds and rhs is
  relaxed to the value that the projected point achieves (docs/paper-notes.md), so the problem is always
  feasible; `MPCStats.relaxed` counts it.

Two solvers solve the same NLP:
- "fast": an SQP with the exact Hessian of the Lagrangian (convexified where indefinite) and an
  l1-merit line search, each QP by CasADi's active-set `qrqp`. All `max_iter` iterations are
  unrolled into one CasADi function (a converged iterate is held through a Switch, so later
  iterations cost nothing), generated to C and compiled once into the user cache (the
  interpreted function is used if the C compiler fails). One call per solve through CasADi's
  buffer interface, warm-started in primal and dual variables.
- "ipopt": CasADi nlpsol + IPOPT, the robust reference.
Either way the returned point is checked for feasibility here; a failed warm-started attempt is
retried once from the Lemma-1 point, and if no attempt succeeds the projected Lemma-1 point is
applied (fallback, counted in MPCStats).
"""

from __future__ import annotations

import hashlib
import math
import os
import subprocess
import tempfile
import threading
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from quadftc.control.config import ControllerConfig
from quadftc.control.geometry import lemma1_attitude, thrust_direction

_NQ = 3  # attitude variables per interval


# --------------------------------------------------------------------------------------------
# Result types
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class MPCStats:
    """What one MPC solve did. solve_ms is measured for reporting only, never used for control."""

    success: bool  # the solver converged to a feasible KKT point (after a retry, if any)
    iterations: int  # SQP (or IPOPT) iterations, all attempts together
    solve_ms: float  # wall time of the whole solve, including set-up and checks [ms]
    fallback_used: bool  # the projected Lemma-1 point was applied
    relaxed: bool  # (18e) was relaxed because the Lemma-1 point broke the input bounds
    cost: float  # (18a) at the applied point
    solver: str = "fast"
    retried: bool = False  # the warm-started attempt failed and a Lemma-1 start was tried
    reason: str = ""  # why an attempt failed (empty on a clean success)
    contraction_active: bool = False  # (18e) holds with equality at the applied point (1e-8)

    @classmethod
    def empty(cls) -> MPCStats:
        return cls(False, 0, 0.0, False, False, float("nan"), solver="none")


@dataclass(frozen=True)
class MPCProblem:
    """One instance of (18): measured errors (18c), estimates, and p_ddot_d over the horizon."""

    e_p: np.ndarray  # (3,) [m]
    e_v: np.ndarray  # (3,) [m/s]
    sigma_p: float  # [kg]
    sigma_p0: np.ndarray  # (3,) [m/s^2]
    pdd: np.ndarray  # (Np, 3) p_ddot_d at the start of each interval [m/s^2]


@dataclass(frozen=True)
class MPCSolution:
    q: np.ndarray  # (Np, 3) attitude profile [rad]; q[0] is applied (19)
    u_T: np.ndarray  # (Np,) thrust profile [N]; u_T[0] is applied (19)
    u_p: np.ndarray  # (3,) virtual control (12) [N]
    q_lemma: np.ndarray  # (3,) Lemma-1 attitude (21a), projected onto Omega_q if needed
    u_T_lemma: float  # Lemma-1 thrust (21b), projected onto Omega_T if needed
    stats: MPCStats


@dataclass(frozen=True)
class WarmStart:
    """The previous solution (primal and dual), shifted by one interval at the next solve."""

    z: np.ndarray
    lam_g: np.ndarray
    lam_x: np.ndarray


@dataclass(frozen=True)
class BuildInfo:
    compiled: bool
    library: str  # path of the compiled solver, or "" when interpreted
    note: str  # why not compiled, if not
    build_s: float


# --------------------------------------------------------------------------------------------
# The NLP, symbolically (works with SX, MX and Opti variables)
# --------------------------------------------------------------------------------------------
def _r(q):
    phi, th, psi = q[0], q[1], q[2]
    return ca.vertcat(
        ca.sin(th) * ca.cos(psi) * ca.cos(phi) + ca.sin(psi) * ca.sin(phi),
        ca.sin(th) * ca.sin(psi) * ca.cos(phi) - ca.cos(psi) * ca.sin(phi),
        ca.cos(th) * ca.cos(phi),
    )


@dataclass(frozen=True)
class _Layout:
    Np: int

    @property
    def nz(self) -> int:
        return (_NQ + 1) * self.Np

    @property
    def ng(self) -> int:
        return self.Np + 1

    # parameter vector: e_p, e_v, sigma_p, sigma_p0, s_hat, rhs, pdd (Np x 3)
    @property
    def np_(self) -> int:
        return 3 + 3 + 1 + 3 + 3 + 1 + 3 * self.Np


def _key(cfg: ControllerConfig) -> tuple:
    """The part of the configuration the NLP depends on (hashable, for caching the build)."""
    m = cfg.mpc
    return (
        cfg.params,
        cfg.gains.lambda_p,
        cfg.bounds.q_bar,
        cfg.bounds.uT_halfwidth,
        cfg.outer_period,
        m.Np,
        m.Q,
        m.Rq,
        m.RT,
        m.quad_points,
    )


def _residuals(cfg: ControllerConfig, z, p):
    """The cost (18a) as a sum of squares: the weighted s_p at the quadrature points of each
    interval, then sqrt(N Delta) Rq^(1/2) q_j and sqrt(N Delta RT) (u_T,j - m g), along the
    prediction (18b) integrated exactly per interval from (18c)."""
    Np = cfg.mpc.Np
    h = cfg.outer_period
    lp = cfg.gains.lambda_p
    mg = cfg.params.hover_thrust
    sq, sr = np.sqrt(np.asarray(cfg.mpc.Q)), np.sqrt(np.asarray(cfg.mpc.Rq))
    gvec = ca.DM([0.0, 0.0, cfg.params.g])
    e_p, e_v = p[0:3], p[3:6]  # (18c)
    sigma_p, sigma_p0 = p[6], p[7:10]
    x, w = np.polynomial.legendre.leggauss(cfg.mpc.quad_points)
    taus, weights = (x + 1.0) * h / 2.0, w * h / 2.0
    res = []
    for j in range(Np):
        qj = z[_NQ * j : _NQ * j + _NQ]
        uT = z[_NQ * Np + j]
        a = -gvec + _r(qj) * uT / sigma_p + sigma_p0 - p[14 + 3 * j : 17 + 3 * j]  # (18b)
        for tau, wq in zip(taus, weights):
            s = lp * (e_p + e_v * tau + 0.5 * a * tau**2) + e_v + a * tau  # s_p = lp e_p + e_v
            res.append(math.sqrt(wq) * sq * s)  # int ||s_p||_Q^2 dt        (18a)
        res.append(math.sqrt(h) * sr * qj)  # N Delta q_j^T Rq q_j            (18a)
        res.append(math.sqrt(h * cfg.mpc.RT) * (uT - mg))  # N Delta RT (u_T - m g)^2
        e_p = e_p + e_v * h + 0.5 * a * h**2  # (18b) exact over the interval
        e_v = e_v + a * h
    return ca.vertcat(*res)


def nlp_expressions(cfg: ControllerConfig, z, p):
    """Cost (18a) and constraints g(z, p) <= ub (18d, 18e) for symbols z (nz) and p (np_);
    works with SX, MX and Opti variables."""
    Np = cfg.mpc.Np
    cost = ca.sumsqr(_residuals(cfg, z, p))  # (18a)
    g = [ca.dot(z[_NQ * j : _NQ * j + _NQ], z[_NQ * j : _NQ * j + _NQ]) for j in range(Np)]  # (18d) ||q_j||^2
    gvec = ca.DM([0.0, 0.0, cfg.params.g])
    e_v, sigma_p, sigma_p0, s_hat, rhs = p[3:6], p[6], p[7:10], p[10:13], p[13]
    a0 = -gvec + _r(z[0:_NQ]) * z[_NQ * Np] / sigma_p + sigma_p0 - p[14:17]
    g.append(
        ca.dot(s_hat, cfg.gains.lambda_p * e_v + a0) - rhs
    )  # (18e) CHOICE (docs/paper-notes.md): at ko only; scaled by 1/||s_p||
    return cost, ca.vertcat(*g)


def _bounds(cfg: ControllerConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    Np = cfg.mpc.Np
    mg, hw = cfg.params.hover_thrust, cfg.bounds.uT_halfwidth
    lbx = np.concatenate([np.full(_NQ * Np, -np.inf), np.full(Np, mg - hw)])
    ubx = np.concatenate([np.full(_NQ * Np, np.inf), np.full(Np, mg + hw)])
    lbg = np.full(Np + 1, -np.inf)
    ubg = np.concatenate([np.full(Np, cfg.bounds.q_bar**2), [0.0]])
    return lbx, ubx, lbg, ubg


# --------------------------------------------------------------------------------------------
# Fast solver: an unrolled SQP with qrqp, generated to C
# --------------------------------------------------------------------------------------------
def _gauss_newton_hessian(cfg: ControllerConfig, z, p, lam_g):
    """CHOICE (numerics, not the paper): the Gauss-Newton Hessian 2 J_r^T J_r of the
    least-squares cost (18a) plus the exact curvature 2 lam_j I of the convex bounds
    ||q_j||^2 <= q_bar^2, i.e. the Hessian of the Lagrangian without the residuals' curvature and
    without that of (18e). Positive definite by construction (the R_q, R_T terms): the last
    resort where even the shifted exact Hessian is not."""
    jr = ca.jacobian(_residuals(cfg, z, p), z)
    Np = cfg.mpc.Np
    curv = ca.vertcat(*[ca.fmax(0, lam_g[j]) * ca.DM.ones(_NQ) for j in range(Np)], ca.DM.zeros(Np))
    return 2 * ca.mtimes(jr.T, jr) + 2 * ca.diag(curv)


def _positive_definite(H, margin: float):
    """1 if the symmetric matrix H (SX) is positive definite with pivots >= margin, else 0:
    an LDL^T factorisation without pivoting, unrolled (n^3/6 operations)."""
    n = H.shape[0]
    L = [[None] * n for _ in range(n)]
    d = [None] * n
    ok = 1
    for j in range(n):
        dj = H[j, j] - sum(L[j][k] ** 2 * d[k] for k in range(j)) if j else H[j, j]
        d[j] = dj
        ok = ca.logic_and(ok, dj >= margin)
        safe = ca.if_else(dj >= margin, dj, 1.0)
        for i in range(j + 1, n):
            lij = H[i, j] - sum(L[i][k] * L[j][k] * d[k] for k in range(j)) if j else H[i, j]
            L[i][j] = lij / safe
    return ok


def _sqp_function(cfg: ControllerConfig) -> ca.Function:
    """The whole SQP as one CasADi function (z0, p, lam_g0, lam_x0) -> (z, lam_g, lam_x, iter,
    pr, du, f): `max_iter` iterations unrolled, each held through a Switch once converged.

    Each iteration: the Hessian of the Lagrangian (exact where positive definite, else shifted by
    the least delta I of MPCConfig.hessian_shifts that makes it so, else Gauss-Newton), the QP by qrqp warm-started with the current
    multipliers, then a backtracking line search on the l1 merit function f + nu ||viol||_1
    (Armijo, step 1, 1/2, ..., all candidates evaluated and the first acceptable one taken;
    the last is taken if none is)."""
    m = cfg.mpc
    lay = _Layout(m.Np)
    nz, ng = lay.nz, lay.ng
    tol = m.tol
    z = ca.SX.sym("z", nz)
    p = ca.SX.sym("p", lay.np_)
    lam_g = ca.SX.sym("lam_g", ng)
    lam_x = ca.SX.sym("lam_x", nz)
    f, g = nlp_expressions(cfg, z, p)
    lbx, ubx, lbg, ubg = (ca.DM(b) for b in _bounds(cfg))
    grad_f = ca.gradient(f, z)
    jac_g = ca.jacobian(g, z)
    h_gn = _gauss_newton_hessian(cfg, z, p, lam_g)
    if m.hessian == "exact":
        h_ex, _ = ca.hessian(f + ca.dot(lam_g, g), z)
        # the exact Hessian if positive definite, else the least shift delta I from a ladder that
        # makes it so (Levenberg-Marquardt-like), else Gauss-Newton
        hess = h_gn
        for delta in reversed((0.0,) + tuple(m.hessian_shifts)):
            shifted = h_ex + delta * ca.SX.eye(nz) if delta else h_ex
            hess = ca.if_else(_positive_definite(shifted, 1e-10), shifted, hess)
    else:
        hess = h_gn
    qp_data = ca.Function("mpc_qp_data", [z, p, lam_g], [hess, grad_f, g, jac_g, f])
    # l1 infeasibility (the box on the thrusts is kept exactly by every QP step)
    l1 = ca.sum1(ca.fmax(0, g - ubg))
    merit_data = ca.Function("mpc_merit", [z, p], [f, l1])
    # KKT residuals: primal infeasibility, stationarity (relative to the gradient),
    # complementarity and the sign of the multipliers (g has upper bounds only).
    pr = ca.norm_inf(ca.vertcat(ca.fmax(0, g - ubg), ca.fmax(0, lbx - z), ca.fmax(0, z - ubx)))
    du = ca.norm_inf(grad_f + ca.mtimes(jac_g.T, lam_g) + lam_x) / ca.fmax(1.0, ca.norm_inf(grad_f))
    finite_ub = ca.if_else(ubx < ca.inf, ubx, z)  # complementarity only where a bound exists
    finite_lb = ca.if_else(lbx > -ca.inf, lbx, z)
    comp = ca.norm_inf(
        ca.vertcat(
            lam_g * ca.fmin(0, g - ubg),
            ca.fmax(0, lam_x) * (finite_ub - z),
            ca.fmin(0, lam_x) * (z - finite_lb),
        )
    )
    bad_sign = ca.norm_inf(ca.fmin(0, lam_g))
    kkt = ca.Function("mpc_kkt", [z, p, lam_g, lam_x], [pr, ca.fmax(du, ca.fmax(comp, bad_sign)), f])

    qp = ca.conic(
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
    Z = ca.MX.sym("z", nz)
    P = ca.MX.sym("p", lay.np_)
    LG = ca.MX.sym("lam_g", ng)
    LX = ca.MX.sym("lam_x", nz)
    IT = ca.MX.sym("it")
    NU = ca.MX.sym("nu")
    H, gf, G, JG, F = qp_data(Z, P, LG)
    sol = qp(h=H, g=gf, a=JG, lba=lbg - G, uba=ubg - G, lbx=lbx - Z, ubx=ubx - Z, lam_x0=LX, lam_a0=LG)
    dz, lg_qp, lx_qp = sol["x"], sol["lam_a"], sol["lam_x"]
    nu = ca.fmax(NU, 1.01 * ca.fmax(ca.norm_inf(lg_qp), ca.norm_inf(lx_qp)))
    _, L1 = merit_data(Z, P)
    phi0 = F + nu * L1
    slope = ca.dot(gf, dz) - nu * L1  # directional derivative bound of the l1 merit
    t = ca.MX(2.0 ** -(m.line_search_steps - 1))  # the last candidate, taken if none passes
    for k in reversed(range(m.line_search_steps)):
        tk = 2.0**-k
        fk, l1k = merit_data(Z + tk * dz, P)
        t = ca.if_else(fk + nu * l1k <= phi0 + 1e-4 * tk * slope, tk, t)
    Zn = Z + t * dz
    LGn = (1 - t) * LG + t * lg_qp
    LXn = (1 - t) * LX + t * lx_qp
    prn, dun, _ = kkt(Zn, P, LGn, LXn)
    step = ca.Function("mpc_sqp_step", [Z, P, LG, LX, IT, NU], [Zn, LGn, LXn, IT + 1, nu, prn, dun])
    hold = ca.Function("mpc_sqp_hold", [Z, P, LG, LX, IT, NU], [Z, LG, LX, IT, NU, 0, 0])
    switch = ca.Function.conditional("mpc_sqp_iter", [step], hold)  # index 0 steps, 1 holds

    pr0, du0, _ = kkt(Z, P, LG, LX)
    done = ca.logic_and(pr0 <= tol, du0 <= tol)
    state = (Z, LG, LX, ca.MX(0), ca.MX(0))
    for _ in range(m.max_iter):
        zk, lgk, lxk, itk, nuk, prk, duk = switch(done, state[0], P, state[1], state[2], state[3], state[4])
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


def _compile(fn: ca.Function) -> tuple[ca.Function, BuildInfo]:
    """Generate C for `fn` and compile it once into the user cache, keyed by the source's hash.
    Any failure (no compiler, compile error, unwritable cache) falls back to `fn` itself."""
    t0 = time.perf_counter()
    try:
        from quadftc.resources import cache_dir

        folder = cache_dir() / "mpc"
        folder.mkdir(parents=True, exist_ok=True)
        cc = os.environ.get("CC", "cc")
        flags = ["-O2", "-fPIC", "-shared"]
        with tempfile.TemporaryDirectory(dir=folder) as tmp:
            gen = ca.CodeGenerator(fn.name() + ".c", {"with_header": False})
            gen.add(fn)
            gen.generate(tmp + os.sep)
            src_path = Path(tmp) / (fn.name() + ".c")
            src = src_path.read_bytes()
            digest = hashlib.sha256(src + " ".join([cc, *flags, ca.__version__]).encode()).hexdigest()[:16]
            lib = folder / f"{fn.name()}_{digest}.so"
            if not lib.exists():
                tmp_lib = Path(tmp) / "out.so"
                subprocess.run(
                    [cc, *flags, str(src_path), "-o", str(tmp_lib), "-lm"],
                    check=True,
                    capture_output=True,
                    timeout=300,
                )
                os.replace(tmp_lib, lib)  # atomic: concurrent builders race harmlessly
        compiled = ca.external(fn.name(), str(lib))
        return compiled, BuildInfo(True, str(lib), "", time.perf_counter() - t0)
    except (OSError, subprocess.SubprocessError, RuntimeError) as exc:
        detail = exc.stderr.decode(errors="replace")[-500:] if isinstance(exc, subprocess.CalledProcessError) else ""
        note = f"{type(exc).__name__}: {exc} {detail}".strip()
        warnings.warn(f"quadftc MPC: C compilation failed, using the interpreted solver ({note})", stacklevel=3)
        return fn, BuildInfo(False, "", note, time.perf_counter() - t0)


@dataclass(frozen=True)
class _Built:
    sqp: ca.Function | None
    info: BuildInfo | None
    ipopt: ca.Function | None
    cost: ca.Function  # (z, p) -> f
    cons: ca.Function  # (z, p) -> g


_BUILDS: dict[tuple, _Built] = {}
# IPOPT's linear solver (MUMPS, as CasADi ships it) is not thread-safe: two solves at once in one
# process (the service flies each run's controller in a thread of its own) crash the process. The
# solves are milliseconds long, so they take turns; the "fast" solver needs no lock.
_IPOPT_LOCK = threading.Lock()


def _build(cfg: ControllerConfig) -> _Built:
    """The solver for `cfg`, built once per process for each NLP (cached on what it depends on)."""
    m = cfg.mpc
    key = (
        _key(cfg),
        m.solver,
        m.codegen,
        m.max_iter,
        m.tol,
        m.hessian,
        m.qp_max_iter,
        m.line_search_steps,
        m.ipopt_max_iter,
        m.hessian_shifts,
    )
    if key not in _BUILDS:
        _BUILDS[key] = _build_uncached(cfg, m.solver, m.codegen, m.max_iter, m.tol)
    return _BUILDS[key]


def _build_uncached(cfg: ControllerConfig, solver: str, codegen: bool, max_iter: int, tol: float) -> _Built:
    lay = _Layout(cfg.mpc.Np)
    z = ca.SX.sym("z", lay.nz)
    p = ca.SX.sym("p", lay.np_)
    f, g = nlp_expressions(cfg, z, p)
    cost = ca.Function("mpc_cost", [z, p], [f])
    cons = ca.Function("mpc_cons", [z, p], [g])
    if solver == "fast":
        fn = _sqp_function(cfg)
        if codegen:
            fn, info = _compile(fn)
        else:
            info = BuildInfo(False, "", "codegen disabled", 0.0)
        return _Built(fn, info, None, cost, cons)
    opts = {
        "print_time": False,
        "ipopt.print_level": 0,
        "ipopt.sb": "yes",
        "ipopt.tol": tol,
        "ipopt.max_iter": cfg.mpc.ipopt_max_iter,
    }
    ipopt = ca.nlpsol("mpc_ipopt", "ipopt", {"x": z, "p": p, "f": f, "g": g}, opts)
    return _Built(None, None, ipopt, cost, cons)


# --------------------------------------------------------------------------------------------
# The MPC
# --------------------------------------------------------------------------------------------
class LyapunovMPC:
    """Solves (18) at one outer sampling instant. The warm start is passed in and returned, never
    kept here; the only state is the solver's argument buffers (no effect on results)."""

    def __init__(self, cfg: ControllerConfig):
        self.cfg = cfg
        m = cfg.mpc
        self._lay = lay = _Layout(m.Np)
        self._built = _build(cfg)
        lbx, ubx, lbg, ubg = _bounds(cfg)
        self._dm_bounds = tuple(ca.DM(b) for b in (lbx, ubx, lbg, ubg))
        Np = m.Np
        # shift by one interval: z_j <- z_{j+1}, the last one repeated
        qi = [min(j + 1, Np - 1) for j in range(Np)]
        self._shift_z = np.array([_NQ * qi[j] + i for j in range(Np) for i in range(_NQ)] + [_NQ * Np + j for j in qi])
        self._shift_g = np.array(qi + [Np])
        self._gvec = np.array([0.0, 0.0, cfg.params.g])
        if self._built.sqp is not None:
            # CasADi's buffer interface: arguments and results live in these numpy arrays, so a
            # call crosses the Python/C boundary without any conversion.
            fn = self._built.sqp
            self._args = [np.zeros(fn.nnz_in(i)) for i in range(fn.n_in())]
            self._res = [np.zeros(fn.nnz_out(i)) for i in range(fn.n_out())]
            self._buf, self._trigger = fn.buffer()
            for i, arr in enumerate(self._args):
                self._buf.set_arg(i, memoryview(arr))
            for i, arr in enumerate(self._res):
                self._buf.set_res(i, memoryview(arr))
        assert lay.nz == _NQ * Np + Np

    @property
    def build_info(self) -> BuildInfo | None:
        """How the fast solver was built (compiled or interpreted); None for IPOPT."""
        return self._built.info

    # -- the auxiliary solution ------------------------------------------------------------
    def virtual_control(self, e_p, e_v, sigma_p: float, sigma_p0, pdd0) -> np.ndarray:
        """u_p of (12), with s_p of (10)."""
        gn = self.cfg.gains
        s_p = gn.lambda_p * np.asarray(e_p) + np.asarray(e_v)
        return sigma_p * (-gn.c_p * s_p - gn.lambda_p * np.asarray(e_v) + self._gvec - sigma_p0 + pdd0)

    def lemma1(self, u_p: np.ndarray) -> tuple[np.ndarray, float, np.ndarray, float]:
        """(21): the raw Lemma-1 point (q0, u0_T) and its projection onto Omega_q x Omega_T."""
        q0, u0T = lemma1_attitude(u_p, self.cfg.psi0)
        b, mg = self.cfg.bounds, self.cfg.params.hover_thrust
        nq = math.sqrt(float(q0 @ q0))
        q_proj = q0 * (b.q_bar / nq) if nq > b.q_bar else q0  # (4) CHOICE: radial projection onto Omega_q
        u_proj = min(max(u0T, mg - b.uT_halfwidth), mg + b.uT_halfwidth)  # onto Omega_T
        return q0, u0T, q_proj, u_proj

    def prepare(self, prob: MPCProblem) -> _Prepared:
        """Everything about `prob` computed before a solver runs: u_p (12), the Lemma-1 point
        (21) and its projection, the (possibly relaxed) right-hand side of (18e), the parameter
        vector of the NLP and the Lemma-1 decision vector (21) over the horizon."""
        cfg, gn = self.cfg, self.cfg.gains
        Np = cfg.mpc.Np
        pdd = np.asarray(prob.pdd, dtype=float).reshape(Np, 3)
        e_p = np.asarray(prob.e_p, dtype=float)
        e_v = np.asarray(prob.e_v, dtype=float)
        sigma_p0 = np.asarray(prob.sigma_p0, dtype=float)
        sigma_p = float(prob.sigma_p)
        s_p = gn.lambda_p * e_p + e_v  # (10)
        ns = math.sqrt(float(s_p @ s_p))
        s_hat = s_p / ns if ns > 0.0 else np.zeros(3)
        u_p = sigma_p * (-gn.c_p * s_p - gn.lambda_p * e_v + self._gvec - sigma_p0 + pdd[0])  # (12)
        q0, u0T, q_proj, u_proj = self.lemma1(u_p)
        rhs = -gn.c_p * ns  # (18e), scaled by 1/||s_p||
        relaxed = (q_proj is not q0) or (u_proj != u0T)
        if relaxed:
            # (18e) CHOICE (docs/paper-notes.md): relax to what the projected Lemma-1 point achieves
            a0 = -self._gvec + thrust_direction(q_proj) * (u_proj / sigma_p) + sigma_p0 - pdd[0]
            rhs = max(rhs, float(s_hat @ (gn.lambda_p * e_v + a0)))
        pvec = np.concatenate([e_p, e_v, [sigma_p], sigma_p0, s_hat, [rhs], pdd.reshape(-1)])
        z_lemma = np.zeros(self._lay.nz)  # (21): the Lemma-1 point first, then q = 0, u_T = m g
        z_lemma[0:_NQ] = q_proj
        z_lemma[_NQ * Np :] = cfg.params.hover_thrust
        z_lemma[_NQ * Np] = u_proj
        return _Prepared(pvec, relaxed, u_p, q_proj, u_proj, z_lemma)

    # -- one solve -------------------------------------------------------------------------
    def solve(self, prob: MPCProblem, warm: WarmStart | None = None) -> tuple[MPCSolution, WarmStart | None]:
        """Solve (18) for `prob`, warm-started from the previous solution `warm` (shifted by one
        interval) if given, else from the Lemma-1 point (with zero multipliers). A failed or
        infeasible attempt is retried once from the Lemma-1 point; if that fails too, the
        projected Lemma-1 point is applied (fallback). Returns the solution and the warm start
        of the next solve (None after a fallback)."""
        t_start = time.perf_counter()
        Np, nz, ng = self.cfg.mpc.Np, self._lay.nz, self._lay.ng
        prep = self.prepare(prob)
        attempts = []
        if warm is not None:
            lam_x = warm.lam_x[self._shift_z]
            lam_x[: _NQ * Np] = 0.0
            attempts.append((warm.z[self._shift_z], warm.lam_g[self._shift_g], lam_x))
        attempts.append((prep.z_lemma, np.zeros(ng), np.zeros(nz)))

        iterations, reasons, result = 0, [], None
        for z0, lg0, lx0 in attempts:
            out, its, reason = self._attempt(z0, prep.pvec, lg0, lx0)
            iterations += its
            if out is not None:
                result = out
                break
            reasons.append(reason)

        if result is not None:
            zn, lam_g, lam_x, f = result
            new_warm = WarmStart(zn, lam_g, lam_x)
        else:  # fallback: the projected Lemma-1 point, feasible by construction of rhs
            zn = prep.z_lemma
            f = float(self._built.cost(ca.DM(zn), ca.DM(prep.pvec)))
            new_warm = None  # the next solve starts again from its Lemma-1 point
        fallback = result is None
        stats = MPCStats(
            success=not fallback,
            iterations=iterations,
            solve_ms=(time.perf_counter() - t_start) * 1e3,
            fallback_used=fallback,
            relaxed=prep.relaxed,
            cost=f,
            solver=self.cfg.mpc.solver,
            retried=warm is not None and len(reasons) >= 1,
            reason="; ".join(reasons),
            contraction_active=bool(self.contraction(zn, prep.pvec) >= -1e-8),
        )
        q = zn[: _NQ * Np].reshape(Np, _NQ).copy()
        u_T = zn[_NQ * Np :].copy()
        return MPCSolution(q, u_T, prep.u_p, prep.q_proj, prep.u_proj, stats), new_warm

    def _attempt(self, z0: np.ndarray, pvec: np.ndarray, lg0: np.ndarray, lx0: np.ndarray):
        """One solver run: ((z, lam_g, lam_x, f) or None, iterations, reason of failure)."""
        m = self.cfg.mpc
        if m.force_fail:
            return None, 0, "forced failure (test hook)"
        if m.solver == "fast":
            a = self._args
            a[0][:], a[1][:], a[2][:], a[3][:] = z0, pvec, lg0, lx0
            self._trigger()
            if self._buf.ret() != 0:  # a QP inside failed: CasADi flags the evaluation
                return None, m.max_iter, "QP failed"
            r = self._res
            its, pr, du, f = int(r[3][0]), float(r[4][0]), float(r[5][0]), float(r[6][0])
            if not (pr <= m.tol and du <= m.tol):
                return None, its, f"not converged in {its} iterations (pr={pr:.1e}, du={du:.1e})"
            z, lam_g, lam_x = r[0].copy(), r[1].copy(), r[2].copy()
        else:
            lbx, ubx, lbg, ubg = self._dm_bounds
            with _IPOPT_LOCK:  # one IPOPT solve at a time in this process; stats() is the last call's
                sol = self._built.ipopt(x0=ca.DM(z0), p=ca.DM(pvec), lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
                st = self._built.ipopt.stats()
            its = int(st.get("iter_count", 0))
            if not st.get("success", False):
                return None, its, f"IPOPT: {st.get('return_status', '?')}"
            z = np.asarray(sol["x"]).reshape(-1)
            lam_g = np.asarray(sol["lam_g"]).reshape(-1)
            lam_x = np.asarray(sol["lam_x"]).reshape(-1)
            f = float(sol["f"])
        violation = self.violation(z, pvec)
        if not violation <= m.feas_tol:  # also catches NaN
            return None, its, f"infeasible point returned (violation {violation:.1e})"
        return (z, lam_g, lam_x, f), its, ""

    def contraction(self, z: np.ndarray, pvec: np.ndarray) -> float:
        """Left minus right-hand side of the scaled (18e) at z (<= 0 where it holds)."""
        Np = self.cfg.mpc.Np
        e_v, sigma_p, sigma_p0, s_hat, rhs, pdd0 = pvec[3:6], pvec[6], pvec[7:10], pvec[10:13], pvec[13], pvec[14:17]
        a0 = -self._gvec + thrust_direction(z[0:_NQ]) * (z[_NQ * Np] / sigma_p) + sigma_p0 - pdd0
        return float(s_hat @ (self.cfg.gains.lambda_p * e_v + a0)) - rhs

    def violation(self, z: np.ndarray, pvec: np.ndarray) -> float:
        """Largest violation of (18d), (18e) at z: our own check, independent of the solver."""
        Np = self.cfg.mpc.Np
        if not np.all(np.isfinite(z)):
            return math.inf
        q = z[: _NQ * Np].reshape(Np, _NQ)
        uT = z[_NQ * Np :]
        b, mg = self.cfg.bounds, self.cfg.params.hover_thrust
        v_q = math.sqrt(float(np.max(np.einsum("ij,ij->i", q, q)))) - b.q_bar
        v_T = float(np.max(np.abs(uT - mg))) - b.uT_halfwidth
        return max(v_q, v_T, self.contraction(z, pvec), 0.0)

    # -- helpers for tests and benchmarks ----------------------------------------------------
    def cost(self, z: np.ndarray, prob: MPCProblem) -> float:
        """(18a) at the decision vector z for `prob`."""
        return float(self._built.cost(ca.DM(np.asarray(z, dtype=float)), ca.DM(self.prepare(prob).pvec)))

    def constraints(self, z: np.ndarray, prob: MPCProblem) -> np.ndarray:
        """g(z) of the NLP: ||q_j||^2 (Np entries), then the scaled (18e) minus its rhs."""
        g = self._built.cons(ca.DM(np.asarray(z, dtype=float)), ca.DM(self.prepare(prob).pvec))
        return np.asarray(g).reshape(-1)


@dataclass(frozen=True)
class _Prepared:
    pvec: np.ndarray
    relaxed: bool
    u_p: np.ndarray
    q_proj: np.ndarray
    u_proj: float
    z_lemma: np.ndarray
