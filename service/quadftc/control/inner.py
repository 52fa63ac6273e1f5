"""The inner loop (Section 4.3), run every Delta: the attitude sliding error (28), the adaptive
rotation law (29) = (26) saturated onto Omega_tau (6b), the sampled adaptive law (27) and the
rotor allocation M^-1 (2).

Usable on its own (e.g. as its own bus participant): `InnerLoop.step(k, q, omega, outer)` takes
the measured attitude and body rates at the integer step k and the latest `OuterSample`.

Note for users: in fault-free flight a small (about 0.2 deg) 2.5 Hz attitude ripple is normal. It
comes from (18e) being active almost always, amplified by the finite-differenced q_r_dot and
q_r_ddot (Remark 3); it is a property of the method, not a bug.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike

from quadftc.control.adaptive import inner_rates
from quadftc.control.config import ControllerConfig
from quadftc.control.mixer import Mixer
from quadftc.control.outer import _vec


class OuterCommand(Protocol):
    """What the inner loop needs of the latest outer sample: `OuterSample` has it (also as decoded
    from the bus), and so may another controller's outer command."""

    @property
    def k(self) -> int:
        """The outer step it was computed at."""

    @property
    def q_r(self) -> np.ndarray:
        """(3,) [rad]"""

    @property
    def u_T(self) -> float:
        """[N]"""


@dataclass(frozen=True)
class InnerSample:
    """What the inner loop publishes at step k."""

    k: int
    t: float  # k Delta [s]
    outer_k: int  # step of the outer sample used
    rotors: np.ndarray  # (4,) rotor thrust commands T1..T4 [N]
    u_T: float  # thrust command (from the outer sample) [N]
    u_tau: np.ndarray  # (3,) applied torque command, after saturation [N m]
    u_tau_raw: np.ndarray  # (3,) (29) before saturation [N m]
    saturated: bool
    q_r: np.ndarray  # (3,) [rad]
    q_r_dot: np.ndarray  # (3,) backward difference over outer samples [rad/s]
    q_r_ddot: np.ndarray  # (3,) [rad/s^2]
    e_q: np.ndarray  # (3,) q - q_r [rad]
    s_q: np.ndarray  # (3,) sliding error (28) [rad/s]
    sigma_q: np.ndarray  # (3,) estimate used at k
    sigma_q0: np.ndarray  # (3,) estimate used at k


History = tuple[tuple[int, np.ndarray], ...]  # the last (<= 3) outer samples (k, q_r)


@dataclass(frozen=True)
class InnerState:
    sigma_q: np.ndarray  # estimates for the next step
    sigma_q0: np.ndarray
    history: History
    q_r_dot: np.ndarray  # held between outer samples
    q_r_ddot: np.ndarray
    k_last: int | None


def reference_derivatives(history: History, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Remark 3: q_r_dot and q_r_ddot by backward differences over the outer samples of q_r
    (spacing from their step numbers, N Delta when none is missed).
    CHOICE: with fewer than 2 samples q_r_dot = 0, with fewer than 3 q_r_ddot = 0 (no kick from
    the first sample at start-up)."""
    zero = np.zeros(3)
    if len(history) < 2:
        return zero, zero
    (k1, q1), (k2, q2) = history[-2], history[-1]
    h1 = (k2 - k1) * dt
    d1 = (q2 - q1) / h1
    if len(history) < 3:
        return d1, zero
    k0, q0 = history[-3]
    h0 = (k1 - k0) * dt
    d0 = (q1 - q0) / h0
    return d1, 2.0 * (d1 - d0) / (h0 + h1)


class InnerLoop:
    """Rotation control (29), adaptation (27) and allocation at every inner step."""

    def __init__(self, cfg: ControllerConfig):
        self.cfg = cfg
        self.mixer = Mixer(cfg.params)
        self._inertia = cfg.params.inertia
        self._floor = cfg.estimate_floor * self._inertia  # CHOICE: sigma_q stays above it (positive)
        self.reset()

    def reset(self) -> None:
        """Back to the initial estimates of Section 6, no q_r history."""
        zero = np.zeros(3)
        self._state = InnerState(
            self.cfg.sigma_q_init, np.array(self.cfg.init.sigma_q0, dtype=float), (), zero, zero, None
        )

    @property
    def state(self) -> InnerState:
        return self._state

    def f_q(self, omega: np.ndarray) -> np.ndarray:
        """f_q(omega) = -I^-1 (omega x I omega) of (23), with the nominal inertia of Table 1."""
        # omega x (I omega), written out: np.cross's generality costs more than the product itself
        # on this path, which runs at every inner step
        w, h = omega, self._inertia * omega
        cross = np.array([w[1] * h[2] - w[2] * h[1], w[2] * h[0] - w[0] * h[2], w[0] * h[1] - w[1] * h[0]])
        f_q: np.ndarray = -cross / self._inertia
        return f_q

    def step(self, k: int, q: ArrayLike, omega: ArrayLike, outer: OuterCommand) -> InnerSample:
        """Inner step k on the measured q, omega and the latest outer sample."""
        st = self._state
        k = self._checked_step(k, st, outer)
        q, omega = _vec(q, "q"), _vec(omega, "omega")
        history, q_r_dot, q_r_ddot = st.history, st.q_r_dot, st.q_r_ddot
        if not history or history[-1][0] != outer.k:  # a new outer sample: update the differences
            history, q_r_dot, q_r_ddot = self._new_reference(history, outer)
        q_r = history[-1][1]
        e_q, s_q, u_raw, u_tau, saturated = self._rotation(st, q, omega, q_r, q_r_dot, q_r_ddot)
        sigma_q_next, sigma_q0_next = self._adapted(st, s_q, u_tau, saturated)
        self._state = InnerState(sigma_q_next, sigma_q0_next, history, q_r_dot, q_r_ddot, k)
        return InnerSample(
            k=k,
            t=k * self.cfg.dt,
            outer_k=int(outer.k),
            rotors=self.mixer.rotors(outer.u_T, u_tau),
            u_T=float(outer.u_T),
            u_tau=u_tau,
            u_tau_raw=u_raw,
            saturated=saturated,
            q_r=q_r,
            q_r_dot=q_r_dot,
            q_r_ddot=q_r_ddot,
            e_q=e_q,
            s_q=s_q,
            sigma_q=st.sigma_q,
            sigma_q0=st.sigma_q0,
        )

    @staticmethod
    def _checked_step(k: int, st: InnerState, outer: OuterCommand) -> int:
        """k as an int, refused unless it follows the last step and the outer sample is not from its future."""
        if not isinstance(k, (int, np.integer)) or k < 0:
            raise ValueError(f"InnerLoop.step: k must be a non-negative integer, got {k!r}")
        k = int(k)
        if st.k_last is not None and k <= st.k_last:
            raise ValueError(f"InnerLoop.step: k={k} does not follow the last step k={st.k_last}; call reset()")
        if outer.k > k:
            raise ValueError(f"InnerLoop.step: outer sample of step {outer.k} is from the future of k={k}")
        return k

    def _new_reference(self, history: History, outer: OuterCommand) -> tuple[History, np.ndarray, np.ndarray]:
        """The q_r history with the new outer sample in it, and q_r_dot, q_r_ddot (Remark 3), held
        until the next one."""
        if history and outer.k < history[-1][0]:
            raise ValueError(f"InnerLoop.step: outer sample of step {outer.k} is older than {history[-1][0]}")
        history = (history + ((int(outer.k), np.array(outer.q_r, dtype=float)),))[-3:]
        q_r_dot, q_r_ddot = reference_derivatives(history, self.cfg.dt)
        return history, q_r_dot, q_r_ddot

    def _rotation(
        self,
        st: InnerState,
        q: np.ndarray,
        omega: np.ndarray,
        q_r: np.ndarray,
        q_r_dot: np.ndarray,
        q_r_ddot: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, bool]:
        """e_q, the sliding error s_q (28), the law (29) and its saturation onto Omega_tau (6b):
        (e_q, s_q, u_raw, u_tau, saturated)."""
        gn = self.cfg.gains
        eps, lq, cq = gn.eps, gn.lambda_q, gn.c_q
        e_q = q - q_r
        e_w = omega - q_r_dot
        s_q = (lq / eps) * e_q + e_w  # (28)
        u_raw = st.sigma_q * (-(cq / eps) * s_q - (lq / eps) * e_w - self.f_q(omega) - st.sigma_q0 + q_r_ddot)  # (29)
        tau_max = self.cfg.bounds.tau_max
        n = math.sqrt(float(u_raw @ u_raw))
        saturated = n > tau_max
        # (6b) CHOICE (docs/paper-notes.md): radial saturation onto Omega_tau
        u_tau = u_raw * (tau_max / n) if saturated else u_raw
        return e_q, s_q, u_raw, u_tau, saturated

    def _adapted(
        self, st: InnerState, s_q: np.ndarray, u_tau: np.ndarray, saturated: bool
    ) -> tuple[np.ndarray, np.ndarray]:
        """The estimates for the next step by the sampled adaptive law (27)."""
        cfg = self.cfg
        _, _, kq, kq0 = cfg.kappa
        if cfg.anti_windup and saturated:  # CHOICE: hold the estimates while saturated
            kq = kq0 = 0.0
        rate_q, rate_q0 = inner_rates(s_q, u_tau, st.sigma_q, cfg.gains.eps, kq, kq0, cfg.inner_adapt_literal)  # (27)
        sigma_q_next = np.maximum(st.sigma_q + cfg.dt * rate_q, self._floor)
        sigma_q0_next = st.sigma_q0 + cfg.dt * rate_q0
        return sigma_q_next, sigma_q0_next
