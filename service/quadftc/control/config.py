"""One typed configuration of the dual-rate controller (Sections 4 and 6 of the paper).

Everything the controller needs is here, written once: Table 1 (through `QuadrotorParams`), the
Section 6 gains, the sampling periods, the MPC weights and bounds, the initial estimates and every
CHOICE that `docs/paper-notes.md` fixes where the paper is silent. All classes are frozen
and hashable (tuples, not arrays); derive a variant with `dataclasses.replace` or `with_`:

    cfg = ControllerConfig.paper()
    no_adapt = cfg.with_(adapt=False)                      # the comparison controller of Section 6
    robust = cfg.with_(mpc=replace(cfg.mpc, solver="ipopt"))
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, ClassVar, Literal

import numpy as np

from quadftc.params import INNER_PERIOD_S, OUTER_EVERY, QuadrotorParams


def _check_positive(owner: str, **values: float) -> None:
    for name, value in values.items():
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ValueError(f"{owner}.{name} must be a finite positive number, got {value!r}")


def _check_nonnegative(owner: str, **values: float) -> None:
    for name, value in values.items():
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
            raise ValueError(f"{owner}.{name} must be a finite non-negative number, got {value!r}")


def _check_rules(owner: str, obj: Any) -> None:
    """The sign and range rules a class states in POSITIVE, NONNEGATIVE and UNIT_INTERVAL."""
    _check_positive(owner, **{n: getattr(obj, n) for n in getattr(obj, "POSITIVE", ())})
    _check_nonnegative(owner, **{n: getattr(obj, n) for n in getattr(obj, "NONNEGATIVE", ())})
    for name in getattr(obj, "UNIT_INTERVAL", ()):
        value = getattr(obj, name)
        if not (isinstance(value, (int, float)) and 0 < value <= 1):
            raise ValueError(f"{owner}.{name} must lie in (0, 1], got {value!r}")


def _check_vec(owner: str, name: str, value: tuple[float, ...], n: int, positive: bool = False) -> None:
    if len(value) != n:
        raise ValueError(f"{owner}.{name} must have {n} entries, got {len(value)}")
    if not all(math.isfinite(float(v)) for v in value):
        raise ValueError(f"{owner}.{name} must be finite, got {value!r}")
    if positive and not all(float(v) > 0 for v in value):
        raise ValueError(f"{owner}.{name} must be positive, got {value!r}")


@dataclass(frozen=True)
class Gains:
    """Control and adaptation gains of Section 6.2 (dimensionless unless noted)."""

    lambda_p: float = 0.5  # (10) s_p = lambda_p e_p + e_v  [1/s]
    lambda_q: float = 1.0  # (28) s_q = (lambda_q/eps) e_q + e_omega
    c_p: float = 7.0  # (12) virtual-control gain, also the decay rate of (18e)  [1/s]
    c_q: float = 7.0  # (29) rotation gain
    kappa_p: float = 0.1  # (17a)
    kappa_p0: float = 1.0  # (17b)
    kappa_q: float = 0.001  # (27a-c)
    kappa_q0: float = 5.0  # (27d)
    eps: float = 0.2  # (8) singular-perturbation parameter epsilon in (0, 1]

    # The fields' rules, in one home: checked here, and generated into the controller FMU's C
    # (quadftc.plant.controller_build), which checks the parameters a master sets by them.
    POSITIVE: ClassVar[tuple[str, ...]] = ("lambda_p", "lambda_q", "c_p", "c_q")
    NONNEGATIVE: ClassVar[tuple[str, ...]] = ("kappa_p", "kappa_p0", "kappa_q", "kappa_q0")
    UNIT_INTERVAL: ClassVar[tuple[str, ...]] = ("eps",)  # in (0, 1]

    def __post_init__(self) -> None:
        _check_rules("Gains", self)


@dataclass(frozen=True)
class Bounds:
    """Input and state constraints (3), (4) and their tightening (6)."""

    T_bar: float = 2.0  # (3a) |T - m g| <= T_bar  [N]
    tau_bar: float = 2.0  # (3b) ||tau|| <= tau_bar  [N m]
    q_bar: float = math.pi / 6  # (4) ||q|| <= q_bar [rad]. CHOICE: pi/6, the paper gives no value.
    # (6a) CHOICE: tightening by 0.5 N, not by the true fault bound (the paper's own fault has
    # sigma_T0 = T_bar, and tightening by it would leave u_T = m g only).
    sigma_T0_bar: float = 0.5
    sigma_tau0_bar: float = 0.0  # (6b) CHOICE: no torque tightening  [N m]

    # The fields' rules (see Gains): (small, large) pairs are "small < large", the tightening (6)
    # leaving a non-empty input set.
    POSITIVE: ClassVar[tuple[str, ...]] = ("T_bar", "tau_bar", "q_bar")
    NONNEGATIVE: ClassVar[tuple[str, ...]] = ("sigma_T0_bar", "sigma_tau0_bar")
    BELOW: ClassVar[tuple[tuple[str, str], ...]] = (("sigma_T0_bar", "T_bar"), ("sigma_tau0_bar", "tau_bar"))

    def __post_init__(self) -> None:
        _check_rules("Bounds", self)
        if any(getattr(self, small) >= getattr(self, large) for small, large in self.BELOW):
            raise ValueError("Bounds: the tightening (6) must leave a non-empty input set")

    @staticmethod
    def tightened(bar: Any, sigma0_bar: Any) -> Any:
        """(6): an input bound tightened by the additive fault's bound; floats, or the CasADi
        symbols of a generated controller (quadftc.control.casadi_tunable)."""
        return bar - sigma0_bar

    @property
    def uT_halfwidth(self) -> float:
        """Omega_T of (6a): |u_T - m g| <= T_bar - sigma_T0_bar  [N]."""
        return float(self.tightened(self.T_bar, self.sigma_T0_bar))

    @property
    def tau_max(self) -> float:
        """Omega_tau of (6b): ||u_tau|| <= tau_bar - sigma_tau0_bar  [N m]."""
        return float(self.tightened(self.tau_bar, self.sigma_tau0_bar))


@dataclass(frozen=True)
class MPCConfig:
    """The Lyapunov-based MPC (18): weights, horizon and the numerical solver."""

    Np: int = 4  # prediction horizon in outer intervals
    Q: tuple[float, float, float] = (10.0, 10.0, 20.0)  # (18a) diagonal of Q
    Rq: tuple[float, float, float] = (10.0, 10.0, 10.0)  # (18a) diagonal of R_q
    RT: float = 0.1  # (18a)
    # (18a) CHOICE: Gauss-Legendre points per interval. With p_ddot_d held per interval the
    # integrand is a quartic in time, which 3 points integrate exactly.
    quad_points: int = 3
    solver: Literal["fast", "ipopt"] = "fast"
    max_iter: int = 20  # SQP iterations of the fast solver; 0 makes every fast solve fail
    # CHOICE (numerics): "exact" Hessian of the Lagrangian where it is positive definite, else
    # shifted by the least of `hessian_shifts` (times I) that makes it so, else the Gauss-Newton
    # one (positive definite, see mpc.sqp.gauss_newton_hessian); "gauss-newton" always uses the latter.
    hessian: Literal["gauss-newton", "exact"] = "exact"
    hessian_shifts: tuple[float, ...] = (1e-3, 1e-2, 1e-1, 1.0)  # tried in turn where H is indefinite
    line_search_steps: int = 6  # backtracking candidates 1, 1/2, ..., 1/32 of the SQP step
    ipopt_max_iter: int = 500
    qp_max_iter: int = 100  # active-set iterations per QP (16 variables need far fewer)
    tol: float = 1e-9  # KKT tolerance (stationarity and primal feasibility)
    feas_tol: float = 1e-6  # our own feasibility check of any returned point
    codegen: bool = True  # compile the fast solver to C in the user cache (fallback: interpreted)
    force_fail: bool = False  # test hook: treat every solve as failed (the fallback path)

    def __post_init__(self) -> None:
        if not (isinstance(self.Np, int) and self.Np >= 1):
            raise ValueError(f"MPCConfig.Np must be a positive integer, got {self.Np!r}")
        if not (isinstance(self.quad_points, int) and 1 <= self.quad_points <= 5):
            raise ValueError(f"MPCConfig.quad_points must be an integer in 1..5, got {self.quad_points!r}")
        if not (isinstance(self.max_iter, int) and self.max_iter >= 0):
            raise ValueError(f"MPCConfig.max_iter must be a non-negative integer, got {self.max_iter!r}")
        if self.hessian not in ("gauss-newton", "exact"):
            raise ValueError(f"MPCConfig.hessian must be 'gauss-newton' or 'exact', got {self.hessian!r}")
        if not (isinstance(self.line_search_steps, int) and self.line_search_steps >= 1):
            raise ValueError(f"MPCConfig.line_search_steps must be a positive integer, got {self.line_search_steps!r}")
        if not (isinstance(self.ipopt_max_iter, int) and self.ipopt_max_iter >= 0):
            raise ValueError(f"MPCConfig.ipopt_max_iter must be a non-negative integer, got {self.ipopt_max_iter!r}")
        if not (isinstance(self.qp_max_iter, int) and self.qp_max_iter >= 1):
            raise ValueError(f"MPCConfig.qp_max_iter must be a positive integer, got {self.qp_max_iter!r}")
        if self.solver not in ("fast", "ipopt"):
            raise ValueError(f"MPCConfig.solver must be 'fast' or 'ipopt', got {self.solver!r}")
        _check_vec("MPCConfig", "Q", self.Q, 3, positive=True)
        _check_vec("MPCConfig", "Rq", self.Rq, 3, positive=True)
        _check_positive("MPCConfig", RT=self.RT, tol=self.tol, feas_tol=self.feas_tol)
        if not all(isinstance(d, (int, float)) and d > 0 for d in self.hessian_shifts):
            raise ValueError(f"MPCConfig.hessian_shifts must be positive numbers, got {self.hessian_shifts!r}")


@dataclass(frozen=True)
class InitialEstimates:
    """Initial adaptive estimates (Section 6.2). None means the nominal value from Table 1."""

    sigma_p: float | None = None  # sigma_p = m / sigma_T; None -> m
    sigma_p0: tuple[float, float, float] = (0.0, 0.0, 0.0)
    # sigma_q = I sigma_tau^-1; None -> (Ixx, Iyy, Izz). CHOICE (docs/paper-notes.md): the paper's
    # sigma_hat_q(0) = "I" is the inertia, i.e. sigma_q with no fault.
    sigma_q: tuple[float, float, float] | None = None
    sigma_q0: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if self.sigma_p is not None:
            _check_positive("InitialEstimates", sigma_p=self.sigma_p)
        _check_vec("InitialEstimates", "sigma_p0", self.sigma_p0, 3)
        if self.sigma_q is not None:
            _check_vec("InitialEstimates", "sigma_q", self.sigma_q, 3, positive=True)
        _check_vec("InitialEstimates", "sigma_q0", self.sigma_q0, 3)


@dataclass(frozen=True)
class PIDGains:
    """The cascaded PID baseline (quadftc.control.pid), in the structure PX4 flies: position P ->
    velocity PID -> attitude P -> rate PID. Tuned for the paper spiral; no fault knowledge."""

    # tuned on the paper spiral and its fault (the rate loop at 1/Delta = 50 Hz, the velocity
    # loop at 1/(N Delta) = 10 Hz, each well below its sampling rate)
    pos_p: float = 2.0  # position error -> velocity setpoint [1/s]
    vel_p: float = 4.0  # velocity error -> acceleration [1/s]
    vel_i: float = 3.0  # [1/s^2]
    vel_d: float = 0.0  # [-]
    att_p: float = 10.0  # attitude error -> rate setpoint [1/s]
    rate_p: float = 30.0  # rate error -> angular acceleration [1/s]
    rate_i: float = 150.0  # [1/s^2]
    rate_d: float = 0.0  # [-]
    vel_i_max: float = 3.0  # bound of the velocity integrator's acceleration [m/s^2]
    rate_i_max: float = 40.0  # bound of the rate integrator's angular acceleration [rad/s^2]

    def __post_init__(self) -> None:
        _check_positive("PIDGains", pos_p=self.pos_p, vel_p=self.vel_p, att_p=self.att_p, rate_p=self.rate_p)
        _check_nonnegative(
            "PIDGains",
            vel_i=self.vel_i,
            vel_d=self.vel_d,
            rate_i=self.rate_i,
            rate_d=self.rate_d,
            vel_i_max=self.vel_i_max,
            rate_i_max=self.rate_i_max,
        )


ControllerKind = Literal["lmpc", "pid"]
CONTROLLER_KINDS: tuple[ControllerKind, ...] = ("lmpc", "pid")
Profile = Literal["paper", "tuned"]
PROFILES: tuple[Profile, ...] = ("paper", "tuned")


@dataclass(frozen=True)
class ControllerConfig:
    """The whole controller. `ControllerConfig.paper()` is Section 6 with the CHOICEs of docs/paper-notes.md."""

    params: QuadrotorParams = field(default_factory=QuadrotorParams)  # Table 1
    gains: Gains = field(default_factory=Gains)
    bounds: Bounds = field(default_factory=Bounds)
    mpc: MPCConfig = field(default_factory=MPCConfig)
    init: InitialEstimates = field(default_factory=InitialEstimates)
    # "lmpc": the paper's dual-rate adaptive MPC; "pid": the cascaded PID baseline, flown through
    # the same mixer, input saturation and sampling periods (it ignores gains, mpc and init)
    kind: ControllerKind = "lmpc"
    pid: PIDGains = field(default_factory=PIDGains)
    dt: float = INNER_PERIOD_S  # inner sampling period Delta [s]
    N: int = OUTER_EVERY  # outer period = N Delta
    adapt: bool = True  # False: all kappa = 0, the comparison controller of Section 6
    psi0: float = 0.0  # (21) CHOICE: desired yaw of the Lemma-1 solution [rad]
    # (27) CHOICE: the law read literally, sigma_q_dot = -eps kappa_q s_breve u / sigma with
    # s_breve = eps s_q, i.e. an eps^2 kappa factor on s_q. False uses eps^1.
    inner_adapt_literal: bool = True
    # CHOICE (not in the paper; off = the paper's laws): anti-windup, hold the estimates while
    # the inputs saturate: (17) when the MPC had to relax (18e) because the Lemma-1 point broke
    # the input bounds, (27) when u_tau was scaled onto Omega_tau. Without it, large initial
    # offsets wind the estimates up (sigma_p to 3 m) while u_T sits at its bound.
    anti_windup: bool = False
    # CHOICE (not in the paper): keep sigma_p and sigma_q above this fraction of their nominal
    # values so that the divisions in (12), (17), (27) stay defined. Never active in Section 6.
    estimate_floor: float = 1e-3

    def __post_init__(self) -> None:
        _check_positive("ControllerConfig", dt=self.dt, estimate_floor=self.estimate_floor)
        if not (isinstance(self.N, int) and self.N >= 1):
            raise ValueError(f"ControllerConfig.N must be a positive integer, got {self.N!r}")
        if not math.isfinite(self.psi0):
            raise ValueError("ControllerConfig.psi0 must be finite")
        if self.kind not in CONTROLLER_KINDS:
            raise ValueError(f"ControllerConfig.kind must be one of {', '.join(CONTROLLER_KINDS)}, got {self.kind!r}")

    @classmethod
    def paper(cls) -> ControllerConfig:
        """Section 6 of the paper with the CHOICEs of docs/paper-notes.md."""
        return cls()

    @classmethod
    def tuned(cls) -> ControllerConfig:
        """The paper's laws, constraints and CHOICEs with other gains (TUNED_GAINS) and the
        anti-windup CHOICE on, found by sweeping the Section 6 studies (the reproduction's report
        shows the sweep, the frontier without anti-windup, and (C1), (C2))."""
        return cls(gains=TUNED_GAINS, anti_windup=True)

    @classmethod
    def profile(cls, name: Profile) -> ControllerConfig:
        """`paper()` or `tuned()` by name."""
        if name not in PROFILES:
            raise ValueError(f"unknown controller profile {name!r}; profiles: {', '.join(PROFILES)}")
        return cls.tuned() if name == "tuned" else cls.paper()

    def with_(self, **changes: Any) -> ControllerConfig:
        """A variant: `cfg.with_(adapt=False)`; nested parts through dataclasses.replace."""
        return replace(self, **changes)

    def with_solver(self, solver: Literal["fast", "ipopt"]) -> ControllerConfig:
        return replace(self, mpc=replace(self.mpc, solver=solver))

    # Derived quantities, computed in one place.
    @property
    def outer_period(self) -> float:
        """N Delta [s]."""
        return self.N * self.dt

    @property
    def kappa(self) -> tuple[float, float, float, float]:
        """(kappa_p, kappa_p0, kappa_q, kappa_q0) in effect: all zero when adapt is False."""
        g = self.gains
        if not self.adapt:
            return (0.0, 0.0, 0.0, 0.0)
        return (g.kappa_p, g.kappa_p0, g.kappa_q, g.kappa_q0)

    @property
    def sigma_p_init(self) -> float:
        return self.params.m if self.init.sigma_p is None else float(self.init.sigma_p)

    @property
    def sigma_q_init(self) -> np.ndarray:
        return self.params.inertia if self.init.sigma_q is None else np.array(self.init.sigma_q, dtype=float)


# The tuned profile's gains (the others as Section 6.2's). Why each differs: the fault's thrust
# bias is taken up by sigma_p0 thirty times faster (kappa_p0), its torque bias through a stiffer
# rotation loop (lambda_q) with a faster (27d) (kappa_q0). With kappa_p0 = 30, (17b) winds sigma_p0
# up while the inputs saturate on a far start (tens of m/s^2, then divergence), so the tuned
# profile holds the estimates while saturated (anti_windup). lambda_p, Q, R_q, R_T, N_p and N stay
# the paper's: the MPC's NLP is then the paper's, and so is its compiled solver.
TUNED_GAINS = Gains(lambda_q=3.0, kappa_p0=30.0, kappa_q0=100.0)
