"""A cascaded PID baseline of the kind PX4 flies: position P -> velocity PID (outer loop, every
N Delta) -> attitude P -> rate PID (inner loop, every Delta), through the paper controller's
mixer M^-1 (2), its tightened input sets (6) and its attitude set (4).

It has no fault knowledge and no estimates: the integrators take up whatever bias a fault
leaves. Its samples fill the estimate fields with the nominal values the PID assumes (sigma_p =
m, sigma_q = I, sigma_p0 = sigma_q0 = 0), and its solve statistics say no MPC ran
(`MPCStats.empty()`). Both loops run on their own as the MPC loops do (the same sample types),
so every engine flies it. The integrators stop while their loop saturates (PX4's anti-reset
windup) and are bounded.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from quadftc.control.config import ControllerConfig
from quadftc.control.controller import DualRate
from quadftc.control.geometry import lemma1_attitude
from quadftc.control.inner import InnerSample, OuterCommand
from quadftc.control.mixer import Mixer
from quadftc.control.mpc import MPCStats
from quadftc.control.outer import OuterSample, _vec
from quadftc.control.reference import PaperSpiral, Reference


def _clip(x: np.ndarray, bound: float) -> np.ndarray:
    clipped: np.ndarray = np.clip(x, -bound, bound)
    return clipped


def _wrap(angle: np.ndarray) -> np.ndarray:
    """Angles onto (-pi, pi], so that a yaw error never takes the long way round."""
    wrapped: np.ndarray = (angle + math.pi) % (2.0 * math.pi) - math.pi
    return wrapped


def _next_step(owner: str, k: int, k_last: int | None, every: int) -> int:
    if not isinstance(k, (int, np.integer)) or k < 0 or k % every:
        raise ValueError(f"{owner}.step: k must be a non-negative multiple of {every}, got {k!r}")
    k = int(k)
    if k_last is not None and k <= k_last:
        raise ValueError(f"{owner}.step: k={k} does not follow the last step k={k_last}; call reset()")
    return k


@dataclass(frozen=True)
class PositionState:
    integral: np.ndarray  # (3,) velocity integrator, as an acceleration [m/s^2]
    e_v: np.ndarray | None  # velocity error of the last step, for the D term [m/s]
    k_last: int | None


class PositionPID:
    """Position P -> velocity PID -> thrust vector -> (q_r, u_T), every N Delta."""

    def __init__(self, cfg: ControllerConfig, reference: Reference):
        self.cfg = cfg
        self.reference = reference
        self._gvec = np.array([0.0, 0.0, cfg.params.g])
        hw = cfg.bounds.uT_halfwidth
        self._thrust = (cfg.params.hover_thrust - hw, cfg.params.hover_thrust + hw)  # Omega_T (6a)
        self.reset()

    def reset(self) -> None:
        self._state = PositionState(np.zeros(3), None, None)

    @property
    def state(self) -> PositionState:
        return self._state

    def step(self, k: int, p: ArrayLike, v: ArrayLike) -> OuterSample:
        cfg, g = self.cfg, self.cfg.pid
        st = self._state
        k = _next_step("PositionPID", k, st.k_last, cfg.N)
        p, v = _vec(p, "p"), _vec(v, "v")
        h, t = cfg.outer_period, k * cfg.dt
        pd, pd_dot, pd_ddot = self.reference.eval(t)
        e_p = p - pd
        e_v = v - (pd_dot - g.pos_p * e_p)  # against the velocity setpoint of the position P
        d = np.zeros(3) if st.e_v is None else (e_v - st.e_v) / h
        accel = pd_ddot - g.vel_p * e_v - st.integral - g.vel_d * d
        u_p = cfg.params.m * (accel + self._gvec)  # thrust vector, nominal mass
        q_r, u_T, saturated = self._attitude_and_thrust(u_p)
        integral = st.integral if saturated else _clip(st.integral + h * g.vel_i * e_v, g.vel_i_max)
        self._state = PositionState(integral, e_v, k)
        return OuterSample(
            k=k,
            t=t,
            q_r=q_r,
            u_T=u_T,
            sigma_p=cfg.params.m,
            sigma_p0=np.zeros(3),
            s_p=e_v,
            stats=MPCStats.empty(),
            pd=pd,
            pd_dot=pd_dot,
            pd_ddot=pd_ddot,
            e_p=e_p,
            e_v=v - pd_dot,
            u_p=u_p,
        )

    def _attitude_and_thrust(self, u_p: np.ndarray) -> tuple[np.ndarray, float, bool]:
        """The attitude whose thrust axis is along u_p (the Lemma-1 map (21)), tilted at most to
        the attitude set (4), and the thrust clamped onto Omega_T; saturated if either bound acted."""
        q0, u0T = lemma1_attitude(u_p, self.cfg.psi0)
        q_bar = self.cfg.bounds.q_bar
        nq = math.sqrt(float(q0 @ q0))
        tilted = nq > q_bar
        q_r = q0 * (q_bar / nq) if tilted else q0
        lo, hi = self._thrust
        u_T = min(max(u0T, lo), hi)
        return q_r, u_T, tilted or u_T != u0T


@dataclass(frozen=True)
class AttitudeState:
    integral: np.ndarray  # (3,) rate integrator, as an angular acceleration [rad/s^2]
    e_w: np.ndarray | None  # rate error of the last step, for the D term [rad/s]
    k_last: int | None


class AttitudePID:
    """Attitude P -> rate PID -> torque, saturated onto Omega_tau (6b), then the mixer, every Delta."""

    def __init__(self, cfg: ControllerConfig):
        self.cfg = cfg
        self.mixer = Mixer(cfg.params)
        self._inertia = cfg.params.inertia
        self.reset()

    def reset(self) -> None:
        self._state = AttitudeState(np.zeros(3), None, None)

    @property
    def state(self) -> AttitudeState:
        return self._state

    def step(self, k: int, q: ArrayLike, omega: ArrayLike, outer: OuterCommand) -> InnerSample:
        cfg, g = self.cfg, self.cfg.pid
        st = self._state
        k = _next_step("AttitudePID", k, st.k_last, 1)
        if outer.k > k:
            raise ValueError(f"AttitudePID.step: outer sample of step {outer.k} is from the future of k={k}")
        q, omega = _vec(q, "q"), _vec(omega, "omega")
        q_r = np.array(outer.q_r, dtype=float)
        e_q = _wrap(q - q_r)
        e_w = omega - g.att_p * (-e_q)  # against the rate setpoint of the attitude P
        d = np.zeros(3) if st.e_w is None else (e_w - st.e_w) / cfg.dt
        u_raw = self._inertia * (-g.rate_p * e_w - st.integral - g.rate_d * d)
        tau_max = cfg.bounds.tau_max
        n = math.sqrt(float(u_raw @ u_raw))
        saturated = n > tau_max
        u_tau = u_raw * (tau_max / n) if saturated else u_raw  # radially, as the paper's loop does
        integral = st.integral if saturated else _clip(st.integral + cfg.dt * g.rate_i * e_w, g.rate_i_max)
        self._state = AttitudeState(integral, e_w, k)
        zero = np.zeros(3)
        return InnerSample(
            k=k,
            t=k * cfg.dt,
            outer_k=int(outer.k),
            rotors=self.mixer.rotors(outer.u_T, u_tau),
            u_T=float(outer.u_T),
            u_tau=u_tau,
            u_tau_raw=u_raw,
            saturated=saturated,
            q_r=q_r,
            q_r_dot=zero,
            q_r_ddot=zero,
            e_q=e_q,
            s_q=e_w,
            sigma_q=self._inertia.copy(),
            sigma_q0=zero,
        )


class CascadedPID(DualRate):
    """The PID baseline as a dual-rate controller: `PositionPID` every N Delta, `AttitudePID` every Delta."""

    outer: PositionPID
    inner: AttitudePID

    def __init__(self, cfg: ControllerConfig | None = None, reference: Reference | None = None):
        cfg = cfg if cfg is not None else ControllerConfig.paper().with_(kind="pid")
        reference = reference if reference is not None else PaperSpiral()
        super().__init__(cfg, reference, PositionPID(cfg, reference), AttitudePID(cfg))
