"""What goes into and comes out of one MPC solve."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class MPCStats:
    """What one MPC solve did. solve_ms is measured for reporting only, never used for control.

    The same type travels on the bus (schema 3 of docs/wire.md): the wire carries success,
    iterations, solve_ms, fallback, relaxed, cost and retried; a decoded sample has the
    defaults below for the rest (solver "" = not known to the receiver)."""

    success: bool = False  # the solver converged to a feasible KKT point (after a retry, if any)
    iterations: int = 0  # SQP (or IPOPT) iterations, all attempts together
    solve_ms: float = 0.0  # wall time of the whole solve, including set-up and checks [ms]
    fallback: bool = False  # the projected Lemma-1 point was applied
    relaxed: bool = False  # (18e) was relaxed because the Lemma-1 point broke the input bounds
    cost: float = float("nan")  # (18a) at the applied point; NaN if there is none
    solver: str = ""  # "fast", "ipopt", "none" (no solve yet) or "" (not known)
    retried: bool = False  # the warm-started attempt failed and a Lemma-1 start was tried
    reason: str = ""  # why an attempt failed (empty on a clean success)
    contraction_active: bool = False  # (18e) holds with equality at the applied point (1e-8)

    @classmethod
    def empty(cls) -> MPCStats:
        return cls(solver="none")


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
class Prepared:
    """Everything about one problem computed before a solver runs (see LyapunovMPC.prepare)."""

    pvec: np.ndarray  # the NLP's parameter vector (see layout.Layout)
    relaxed: bool  # (18e) relaxed to what the projected Lemma-1 point achieves
    u_p: np.ndarray  # (3,) virtual control (12) [N]
    q_proj: np.ndarray  # (3,) Lemma-1 attitude, projected onto Omega_q
    u_proj: float  # Lemma-1 thrust, projected onto Omega_T
    z_lemma: np.ndarray  # the Lemma-1 decision vector over the horizon (21)


@dataclass(frozen=True)
class BuildInfo:
    compiled: bool
    library: str  # path of the compiled solver, or "" when interpreted
    note: str  # why not compiled, if not
    build_s: float
