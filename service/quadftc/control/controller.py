"""The dual-rate controller (Section 4.1): the outer loop every N steps, the inner loop every
step, composed exactly as two separate participants would be (so running `OuterLoop` and
`InnerLoop` apart gives bitwise the same numbers).

Scheduling is by the integer step k (outer when k % N == 0), never by accumulated float time;
the time is t = k Delta. The latest outer sample is held (zero-order hold) between outer steps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike

from quadftc.control.config import ControllerConfig
from quadftc.control.inner import InnerLoop, InnerSample
from quadftc.control.mpc import MPCStats, Solvers
from quadftc.control.outer import OuterLoop, OuterSample
from quadftc.control.reference import PaperSpiral, Reference


@dataclass(frozen=True)
class ControlStep:
    """Everything one step of the controller produced, for the plant and for telemetry."""

    k: int
    t: float  # k Delta [s]
    outer_updated: bool  # the outer loop ran at this step
    u_T: float  # thrust command [N]
    u_tau: np.ndarray  # (3,) applied torque command (saturated) [N m]
    rotors: np.ndarray  # (4,) rotor thrust commands T1..T4 [N]
    saturated: bool  # u_tau was scaled onto Omega_tau
    q_r: np.ndarray  # (3,) attitude reference [rad]
    q_r_dot: np.ndarray  # (3,) [rad/s]
    q_r_ddot: np.ndarray  # (3,) [rad/s^2]
    pd: np.ndarray  # (3,) reference position at the last outer step [m]
    e_p: np.ndarray  # (3,) position error at the last outer step [m]
    s_p: np.ndarray  # (3,) (10) at the last outer step
    s_q: np.ndarray  # (3,) (28) at this step
    sigma_p: float  # estimates in use
    sigma_p0: np.ndarray  # (3,)
    sigma_q: np.ndarray  # (3,)
    sigma_q0: np.ndarray  # (3,)
    mpc: MPCStats  # of the latest MPC solve


def compose(outer: OuterSample, inner: InnerSample, outer_updated: bool) -> ControlStep:
    """The telemetry record of one step from the two loops' samples."""
    return ControlStep(
        k=inner.k,
        t=inner.t,
        outer_updated=outer_updated,
        u_T=inner.u_T,
        u_tau=inner.u_tau,
        rotors=inner.rotors,
        saturated=inner.saturated,
        q_r=inner.q_r,
        q_r_dot=inner.q_r_dot,
        q_r_ddot=inner.q_r_ddot,
        pd=outer.pd,
        e_p=outer.e_p,
        s_p=outer.s_p,
        s_q=inner.s_q,
        sigma_p=outer.sigma_p,
        sigma_p0=outer.sigma_p0,
        sigma_q=inner.sigma_q,
        sigma_q0=inner.sigma_q0,
        mpc=outer.stats,
    )


class OuterLaw(Protocol):
    """The slow loop of a dual-rate controller: every N Delta, from p and v."""

    def reset(self) -> None: ...

    def step(self, k: int, p: ArrayLike, v: ArrayLike) -> OuterSample: ...


class InnerLaw(Protocol):
    """The fast loop: every Delta, from q, omega and the latest outer sample."""

    def reset(self) -> None: ...

    def step(self, k: int, q: ArrayLike, omega: ArrayLike, outer: OuterSample) -> InnerSample: ...


class DualRate:
    """`step(k, p, v, q, omega)` at every inner step k = 0, 1, 2, ...: runs the outer loop when
    k % N == 0 and the inner loop always. The loops are given; `DualRateController` is the paper's."""

    def __init__(self, cfg: ControllerConfig, reference: Reference, outer: OuterLaw, inner: InnerLaw):
        self.cfg = cfg
        self.reference = reference
        self.outer = outer
        self.inner = inner
        self._latest: OuterSample | None = None

    def reset(self) -> None:
        self.outer.reset()
        self.inner.reset()
        self._latest = None

    @property
    def latest_outer(self) -> OuterSample | None:
        return self._latest

    def step(
        self, k: int, p: ArrayLike, v: ArrayLike, q: ArrayLike, omega: ArrayLike, t: float | None = None
    ) -> ControlStep:
        """One inner step. `t`, if given, must equal k Delta (a check, never used to schedule)."""
        name = type(self).__name__
        if not isinstance(k, (int, np.integer)) or k < 0:
            raise ValueError(f"{name}.step: k must be a non-negative integer, got {k!r}")
        k = int(k)
        if t is not None and not math.isclose(t, k * self.cfg.dt, rel_tol=1e-9, abs_tol=1e-9):
            raise ValueError(f"{name}.step: t={t} is not k*dt={k * self.cfg.dt} (scheduling is by k)")
        outer_updated = k % self.cfg.N == 0
        if outer_updated:
            self._latest = self.outer.step(k, p, v)
        elif self._latest is None:
            raise ValueError(f"{name}.step: the first step must be an outer step (k % N == 0), got k={k}")
        inner = self.inner.step(k, q, omega, self._latest)
        return compose(self._latest, inner, outer_updated)


class DualRateController(DualRate):
    """The paper's controller: the MPC outer loop (Section 4.2) and the adaptive inner loop (4.3)."""

    outer: OuterLoop
    inner: InnerLoop

    def __init__(
        self, cfg: ControllerConfig | None = None, reference: Reference | None = None, solvers: Solvers | None = None
    ):
        cfg = cfg if cfg is not None else ControllerConfig.paper()
        reference = reference if reference is not None else PaperSpiral()
        # solvers: how the MPC's solver is built and run (quadftc.control.mpc.Solvers); None is
        # the pure default (built for this controller, interpreted)
        super().__init__(cfg, reference, OuterLoop(cfg, reference, solvers), InnerLoop(cfg))
