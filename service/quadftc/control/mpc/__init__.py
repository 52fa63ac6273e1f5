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
  iterations cost nothing). Compiled to C by the `solvers` backend handed in
  (quadftc.codegen; interpreted by default or if the C compiler fails). One call per solve
  through CasADi's buffer interface, warm-started in primal and dual variables.
- "ipopt": CasADi nlpsol + IPOPT, the robust reference.
Either way the returned point is checked for feasibility here; a failed warm-started attempt is
retried once from the Lemma-1 point, and if no attempt succeeds the projected Lemma-1 point is
applied (fallback, counted in MPCStats).

The bounds (18d) are run-time parameters of both solvers: one built solver serves every T_bar,
sigma_T0_bar and q_bar.

Modules: `types` (problem, solution, stats), `layout` (offsets in z and p), `nlp` (cost,
constraints, bounds), `sqp` (the unrolled SQP), `backend` (what is handed in: cache, compiler,
IPOPT calls), `build` (the functions for one configuration), `solver` (LyapunovMPC).
"""

from quadftc.control.mpc.backend import Interpreted, Solvers
from quadftc.control.mpc.layout import Layout
from quadftc.control.mpc.nlp import bound_values, bound_vectors, nlp_expressions
from quadftc.control.mpc.solver import LyapunovMPC
from quadftc.control.mpc.types import BuildInfo, MPCProblem, MPCSolution, MPCStats, Prepared, WarmStart

__all__ = [
    "BuildInfo",
    "Interpreted",
    "Layout",
    "LyapunovMPC",
    "MPCProblem",
    "MPCSolution",
    "MPCStats",
    "Prepared",
    "Solvers",
    "WarmStart",
    "bound_values",
    "bound_vectors",
    "nlp_expressions",
]
