"""The outer loop (Section 4.2), run every N Delta: errors (10), the MPC (18) with its Lemma-1
fallback (21), and the sampled adaptive law (17).

Usable on its own (e.g. as its own bus participant): `OuterLoop.step(k, p, v)` takes the
measured position and inertial velocity at the integer step k (a multiple of N) and returns an
`OuterSample`, a small frozen dataclass with everything the inner loop and telemetry need.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from quadftc.control.adaptive import outer_rates
from quadftc.control.config import ControllerConfig
from quadftc.control.mpc import LyapunovMPC, MPCProblem, MPCStats, Solvers, WarmStart
from quadftc.control.reference import Reference
from quadftc.types import readonly_vector


def _vec(x: ArrayLike, name: str, n: int = 3) -> np.ndarray:
    arr = np.asarray(x, dtype=float).reshape(-1)
    if arr.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},), got {np.shape(x)}")
    return arr


def _nan3() -> np.ndarray:
    return np.full(3, np.nan)


@dataclass(frozen=True)
class OuterSample:
    """What the outer loop publishes at step k = ko (held by the inner loop until the next one).

    The same type travels on the bus (schema 3 of docs/wire.md). The fields up to `stats` are
    on the wire; the rest are not, and a decoded sample has NaN there (unknown to the receiver).
    The vectors are read-only copies."""

    k: int
    t: float  # k Delta [s]
    q_r: np.ndarray  # (3,) attitude reference (19) [rad]
    u_T: float  # thrust command (19) [N]
    sigma_p: float  # estimate used at k [kg]
    sigma_p0: np.ndarray  # (3,) estimate used at k [m/s^2]
    s_p: np.ndarray  # (3,) sliding error (10) [m/s]
    stats: MPCStats = field(default_factory=MPCStats)
    # not on the wire
    pd: np.ndarray = field(default_factory=_nan3)  # (3,) reference position [m]
    pd_dot: np.ndarray = field(default_factory=_nan3)  # (3,) [m/s]
    pd_ddot: np.ndarray = field(default_factory=_nan3)  # (3,) [m/s^2]
    e_p: np.ndarray = field(default_factory=_nan3)  # (3,) p - pd [m]
    e_v: np.ndarray = field(default_factory=_nan3)  # (3,) v - pd_dot [m/s]
    u_p: np.ndarray = field(default_factory=_nan3)  # (3,) virtual control (12) [N]

    def __post_init__(self) -> None:
        for name in ("q_r", "sigma_p0", "s_p", "pd", "pd_dot", "pd_ddot", "e_p", "e_v", "u_p"):
            object.__setattr__(self, name, readonly_vector(getattr(self, name), 3, name))


@dataclass(frozen=True)
class OuterState:
    sigma_p: float  # estimates for the next solve
    sigma_p0: np.ndarray
    warm: WarmStart | None  # previous MPC solution
    k_last: int | None  # step of the last solve


class OuterLoop:
    """Errors (10), MPC (18) and adaptation (17) at every outer sampling instant."""

    def __init__(self, cfg: ControllerConfig, reference: Reference, solvers: Solvers | None = None):
        self.cfg = cfg
        self.reference = reference
        self.mpc = LyapunovMPC(cfg, solvers)
        h = cfg.outer_period
        # times of the Np interval starts relative to ko, for p_ddot_d over the horizon (18b)
        self._horizon = np.arange(cfg.mpc.Np) * h
        self.reset()

    def reset(self) -> None:
        """Back to the initial estimates of Section 6 and a cold MPC start."""
        self._state = OuterState(self.cfg.sigma_p_init, np.array(self.cfg.init.sigma_p0, dtype=float), None, None)

    @property
    def state(self) -> OuterState:
        return self._state

    def step(self, k: int, p: ArrayLike, v: ArrayLike) -> OuterSample:
        cfg, gn = self.cfg, self.cfg.gains
        if not isinstance(k, (int, np.integer)) or k < 0 or k % cfg.N:
            raise ValueError(f"OuterLoop.step: k must be a non-negative multiple of N={cfg.N}, got {k!r}")
        k = int(k)
        st = self._state
        if st.k_last is not None and k <= st.k_last:
            raise ValueError(f"OuterLoop.step: k={k} does not follow the last step k={st.k_last}; call reset()")
        p, v = _vec(p, "p"), _vec(v, "v")
        t = k * cfg.dt
        # CHOICE: p_ddot_d over the horizon sampled at the start of each interval (see quadftc.control.mpc)
        pds, pds_dot, pds_ddot = self.reference.eval_many(t + self._horizon)
        e_p = p - pds[0]  # the reference at ko is the first point of the horizon's
        e_v = v - pds_dot[0]
        s_p = gn.lambda_p * e_p + e_v  # (10)

        sol, warm = self.mpc.solve(MPCProblem(e_p, e_v, st.sigma_p, st.sigma_p0, pds_ddot), st.warm)
        q_r, u_T = sol.q[0], float(sol.u_T[0])  # (19) receding horizon

        # (17): rates at ko held over [ko, ko + N), explicit update with the values at ko
        kp, kp0, _, _ = cfg.kappa
        if cfg.anti_windup and sol.stats.relaxed:  # CHOICE: hold the estimates while saturated
            kp = kp0 = 0.0
        rate_p, rate_p0 = outer_rates(s_p, u_T, q_r, st.sigma_p, kp, kp0)
        h = cfg.outer_period
        sigma_p_next = max(st.sigma_p + h * rate_p, cfg.estimate_floor * cfg.params.m)  # CHOICE: floor
        sigma_p0_next = st.sigma_p0 + h * rate_p0
        self._state = OuterState(sigma_p_next, sigma_p0_next, warm, k)
        return OuterSample(
            k=k,
            t=t,
            q_r=q_r,
            u_T=u_T,
            pd=pds[0],
            pd_dot=pds_dot[0],
            pd_ddot=pds_ddot[0],
            e_p=e_p,
            e_v=e_v,
            s_p=s_p,
            u_p=sol.u_p,
            sigma_p=st.sigma_p,
            sigma_p0=st.sigma_p0,
            stats=sol.stats,
        )
