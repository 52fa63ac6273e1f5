"""LyapunovMPC: one solve of (18) at an outer sampling instant, with the Lemma-1 point (21) as the
start, the relaxation of (18e) and the fallback."""

from __future__ import annotations

import math
import time

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike

from quadftc.control.config import ControllerConfig
from quadftc.control.geometry import lemma1_attitude, thrust_direction
from quadftc.control.mpc.backend import Interpreted, Solvers
from quadftc.control.mpc.build import Built, build
from quadftc.control.mpc.layout import NQ, Layout
from quadftc.control.mpc.nlp import bound_values, bound_vectors
from quadftc.control.mpc.types import BuildInfo, MPCProblem, MPCSolution, MPCStats, Prepared, WarmStart

Start = tuple[np.ndarray, np.ndarray, np.ndarray]  # (z0, lam_g0, lam_x0)
Point = tuple[np.ndarray, np.ndarray, np.ndarray, float]  # a solver's (z, lam_g, lam_x, f)
Outcome = tuple[Point | None, int, str]  # (the point or None, iterations, reason of failure)


class LyapunovMPC:
    """Solves (18) at one outer sampling instant. The warm start is passed in and returned, never
    kept here; the only state is the solver's argument buffers (no effect on results).

    `solvers` builds and runs the CasADi functions (see backend.Solvers); by default they are
    built for this object alone and run interpreted."""

    def __init__(self, cfg: ControllerConfig, solvers: Solvers | None = None):
        self.cfg = cfg
        self._solvers = solvers if solvers is not None else Interpreted()
        Np = cfg.mpc.Np
        self._lay = lay = Layout(Np)
        self._built = build(cfg, self._solvers)
        self._bounds = bound_values(cfg)
        self._dm_bounds = tuple(ca.DM(b) for b in bound_vectors(cfg))
        # shift by one interval: z_j <- z_{j+1}, the last one repeated
        qi = [min(j + 1, Np - 1) for j in range(Np)]
        self._shift_z = np.array([NQ * qi[j] + i for j in range(Np) for i in range(NQ)] + [lay.u_T(j) for j in qi])
        self._shift_g = np.array(qi + [Np])
        self._gvec = np.array([0.0, 0.0, cfg.params.g])
        self._q0, self._uT0, self._pdd0 = lay.q(0), lay.u_T(0), lay.pdd(0)  # what (18e) reads
        if self._built.sqp is not None:
            self._bind_buffers(self._built.sqp)

    def _bind_buffers(self, fn: ca.Function) -> None:
        """CasADi's buffer interface: arguments and results live in these numpy arrays, so a call
        crosses the Python/C boundary without any conversion."""
        self._args = [np.zeros(fn.nnz_in(i)) for i in range(fn.n_in())]
        self._res = [np.zeros(fn.nnz_out(i)) for i in range(fn.n_out())]
        self._buf, self._trigger = fn.buffer()
        # the binding reads the size from the buffer (its stubs ask for it as an argument)
        for i, arr in enumerate(self._args):
            self._buf.set_arg(i, memoryview(arr))  # type: ignore[call-arg, arg-type]
        for i, arr in enumerate(self._res):
            self._buf.set_res(i, memoryview(arr))  # type: ignore[call-arg, arg-type]

    @property
    def build_info(self) -> BuildInfo | None:
        """How the fast solver was built (compiled or interpreted); None for IPOPT."""
        return self._built.info

    @property
    def built(self) -> Built:
        """The CasADi functions this MPC runs, shared with every configuration of the same build
        key through the `solvers` backend."""
        return self._built

    # -- the auxiliary solution ------------------------------------------------------------
    def virtual_control(
        self, e_p: ArrayLike, e_v: ArrayLike, sigma_p: float, sigma_p0: ArrayLike, pdd0: ArrayLike
    ) -> np.ndarray:
        """u_p of (12), with s_p of (10)."""
        s_p = self.cfg.gains.lambda_p * np.asarray(e_p) + np.asarray(e_v)
        return self._u_p(s_p, np.asarray(e_v), sigma_p, sigma_p0, pdd0)

    def _u_p(
        self, s_p: np.ndarray, e_v: np.ndarray, sigma_p: float, sigma_p0: ArrayLike, pdd0: ArrayLike
    ) -> np.ndarray:
        """(12) for a given s_p."""
        gn = self.cfg.gains
        u_p: np.ndarray = sigma_p * (-gn.c_p * s_p - gn.lambda_p * e_v + self._gvec - sigma_p0 + pdd0)
        return u_p

    def lemma1(self, u_p: np.ndarray) -> tuple[np.ndarray, float, np.ndarray, float]:
        """(21): the raw Lemma-1 point (q0, u0_T) and its projection onto Omega_q x Omega_T."""
        q0, u0T = lemma1_attitude(u_p, self.cfg.psi0)
        q_bar = self.cfg.bounds.q_bar
        nq = math.sqrt(float(q0 @ q0))
        q_proj = q0 * (q_bar / nq) if nq > q_bar else q0  # (4) CHOICE: radial projection onto Omega_q
        u_T_min, u_T_max, _ = self._bounds
        u_proj = min(max(u0T, float(u_T_min)), float(u_T_max))  # onto Omega_T
        return q0, u0T, q_proj, u_proj

    def prepare(self, prob: MPCProblem) -> Prepared:
        """Everything about `prob` computed before a solver runs: u_p (12), the Lemma-1 point
        (21) and its projection, the (possibly relaxed) right-hand side of (18e), the parameter
        vector of the NLP and the Lemma-1 decision vector (21) over the horizon."""
        cfg, gn, lay = self.cfg, self.cfg.gains, self._lay
        pdd = np.asarray(prob.pdd, dtype=float).reshape(lay.Np, 3)
        e_p = np.asarray(prob.e_p, dtype=float)
        e_v = np.asarray(prob.e_v, dtype=float)
        sigma_p0 = np.asarray(prob.sigma_p0, dtype=float)
        sigma_p = float(prob.sigma_p)
        s_p = gn.lambda_p * e_p + e_v  # (10)
        ns = math.sqrt(float(s_p @ s_p))
        s_hat = s_p / ns if ns > 0.0 else np.zeros(3)
        u_p = self._u_p(s_p, e_v, sigma_p, sigma_p0, pdd[0])  # (12)
        q0, u0T, q_proj, u_proj = self.lemma1(u_p)
        rhs = -gn.c_p * ns  # (18e), scaled by 1/||s_p||
        relaxed = (q_proj is not q0) or (u_proj != u0T)
        if relaxed:
            # (18e) CHOICE (docs/paper-notes.md): relax to what the projected Lemma-1 point achieves
            a0 = -self._gvec + thrust_direction(q_proj) * (u_proj / sigma_p) + sigma_p0 - pdd[0]
            rhs = max(rhs, float(s_hat @ (gn.lambda_p * e_v + a0)))
        pvec = lay.pack(e_p, e_v, sigma_p, sigma_p0, s_hat, rhs, pdd, self._bounds)
        z_lemma = np.zeros(lay.nz)  # (21): the Lemma-1 point first, then q = 0, u_T = m g
        z_lemma[self._q0] = q_proj
        z_lemma[lay.thrusts] = cfg.params.hover_thrust
        z_lemma[self._uT0] = u_proj
        return Prepared(pvec, relaxed, u_p, q_proj, u_proj, z_lemma)

    # -- one solve -------------------------------------------------------------------------
    def solve(self, prob: MPCProblem, warm: WarmStart | None = None) -> tuple[MPCSolution, WarmStart | None]:
        """Solve (18) for `prob`, warm-started from the previous solution `warm` (shifted by one
        interval) if given, else from the Lemma-1 point (with zero multipliers). A failed or
        infeasible attempt is retried once from the Lemma-1 point; if that fails too, the
        projected Lemma-1 point is applied (fallback). Returns the solution and the warm start
        of the next solve (None after a fallback)."""
        t_start = time.perf_counter()
        lay = self._lay
        prep = self.prepare(prob)
        result, iterations, reasons = self._first_success(self._starts(prep, warm), prep.pvec)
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
            fallback=fallback,
            relaxed=prep.relaxed,
            cost=f,
            solver=self.cfg.mpc.solver,
            retried=warm is not None and len(reasons) >= 1,
            reason="; ".join(reasons),
            contraction_active=bool(self.contraction(zn, prep.pvec) >= -1e-8),
        )
        q = zn[: lay.nq].reshape(lay.Np, NQ).copy()
        u_T = zn[lay.thrusts].copy()
        return MPCSolution(q, u_T, prep.u_p, prep.q_proj, prep.u_proj, stats), new_warm

    def _starts(self, prep: Prepared, warm: WarmStart | None) -> list[Start]:
        """(z0, lam_g0, lam_x0) to try in turn: the shifted warm start if any, then the Lemma-1
        point with zero multipliers."""
        lay = self._lay
        starts = []
        if warm is not None:
            lam_x = warm.lam_x[self._shift_z]
            lam_x[: lay.nq] = 0.0
            starts.append((warm.z[self._shift_z], warm.lam_g[self._shift_g], lam_x))
        starts.append((prep.z_lemma, np.zeros(lay.ng), np.zeros(lay.nz)))
        return starts

    def _first_success(self, starts: list[Start], pvec: np.ndarray) -> tuple[Point | None, int, list[str]]:
        """(the first successful attempt's (z, lam_g, lam_x, f) or None, iterations of all
        attempts, reasons of the failed ones)."""
        iterations = 0
        reasons: list[str] = []
        for z0, lg0, lx0 in starts:
            out, its, reason = self._attempt(z0, pvec, lg0, lx0)
            iterations += its
            if out is not None:
                return out, iterations, reasons
            reasons.append(reason)
        return None, iterations, reasons

    def _attempt(self, z0: np.ndarray, pvec: np.ndarray, lg0: np.ndarray, lx0: np.ndarray) -> Outcome:
        """One solver run: ((z, lam_g, lam_x, f) or None, iterations, reason of failure)."""
        m = self.cfg.mpc
        if m.force_fail:
            return None, 0, "forced failure (test hook)"
        run = self._run_fast if m.solver == "fast" else self._run_ipopt
        out, its, reason = run(z0, pvec, lg0, lx0)
        if out is None:
            return None, its, reason
        violation = self.violation(out[0], pvec)
        if not violation <= m.feas_tol:  # also catches NaN
            return None, its, f"infeasible point returned (violation {violation:.1e})"
        return out, its, ""

    def _run_fast(self, z0: np.ndarray, pvec: np.ndarray, lg0: np.ndarray, lx0: np.ndarray) -> Outcome:
        m = self.cfg.mpc
        a = self._args
        a[0][:], a[1][:], a[2][:], a[3][:] = z0, pvec, lg0, lx0
        self._trigger()
        if self._buf.ret() != 0:  # a QP inside failed: CasADi flags the evaluation
            return None, m.max_iter, "QP failed"
        r = self._res
        its, pr, du, f = int(r[3][0]), float(r[4][0]), float(r[5][0]), float(r[6][0])
        if not (pr <= m.tol and du <= m.tol):
            return None, its, f"not converged in {its} iterations (pr={pr:.1e}, du={du:.1e})"
        return (r[0].copy(), r[1].copy(), r[2].copy(), f), its, ""

    def _run_ipopt(self, z0: np.ndarray, pvec: np.ndarray, lg0: np.ndarray, lx0: np.ndarray) -> Outcome:
        lbx, ubx, lbg, ubg = self._dm_bounds
        ipopt = self._built.ipopt
        assert ipopt is not None  # built for solver="ipopt"
        sol, st = self._solvers.call_ipopt(ipopt, x0=ca.DM(z0), p=ca.DM(pvec), lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        its = int(st.get("iter_count", 0))
        if not st.get("success", False):
            return None, its, f"IPOPT: {st.get('return_status', '?')}"
        z = np.asarray(sol["x"]).reshape(-1)
        lam_g = np.asarray(sol["lam_g"]).reshape(-1)
        lam_x = np.asarray(sol["lam_x"]).reshape(-1)
        return (z, lam_g, lam_x, float(sol["f"])), its, ""

    def contraction(self, z: np.ndarray, pvec: np.ndarray) -> float:
        """Left minus right-hand side of the scaled (18e) at z (<= 0 where it holds)."""
        lay = self._lay
        a0 = (
            -self._gvec
            + thrust_direction(z[self._q0]) * (z[self._uT0] / pvec[lay.sigma_p])
            + pvec[lay.sigma_p0]
            - pvec[self._pdd0]
        )
        return float(pvec[lay.s_hat] @ (self.cfg.gains.lambda_p * pvec[lay.e_v] + a0) - pvec[lay.rhs])

    def violation(self, z: np.ndarray, pvec: np.ndarray) -> float:
        """Largest violation of (18d), (18e) at z: our own check, independent of the solver."""
        lay = self._lay
        if not np.all(np.isfinite(z)):
            return math.inf
        q = z[: lay.nq].reshape(lay.Np, NQ)
        uT = z[lay.thrusts]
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
