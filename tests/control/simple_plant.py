"""A small numpy model of eq. (1) with the fault model (5), for developing and testing the
controller without the FMU (the integration tests repeat the figures on the real FMU).

    p_dot = v,  m v_dot = -m [0, 0, g] + r(q) T + wind,  q_dot = omega,  I omega_dot = -omega x I omega + tau
    [T, tau] = diag(sigma_T, sigma_tau) M rotors + M bias   (the paper's fault: bias on rotors 1, 4)

RK4 with `substeps` steps per controller period, inputs held (zero-order hold).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from quadftc.control.config import ControllerConfig
from quadftc.control.controller import ControlStep, DualRateController
from quadftc.control.geometry import thrust_direction
from quadftc.control.reference import PaperSpiral, Reference
from quadftc.params import QuadrotorParams


@dataclass(frozen=True)
class Fault:
    """From t_start on: T = sigma_T (M rotors)_T + (M bias)_T, tau = sigma_tau (M rotors)_tau + (M bias)_tau."""

    t_start: float = 15.0
    sigma_T: float = 0.9
    sigma_tau: float = 0.9
    bias: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 1.0)  # [N] per rotor


PAPER_FAULT = Fault()


def _deriv(x: np.ndarray, T: float, tau: np.ndarray, prm: QuadrotorParams, inertia: np.ndarray) -> np.ndarray:
    v, q, w = x[3:6], x[6:9], x[9:12]
    acc = thrust_direction(q) * (T / prm.m) - np.array([0.0, 0.0, prm.g])
    wdot = (tau - np.cross(w, inertia * w)) / inertia
    return np.concatenate([v, acc, w, wdot])


@dataclass
class SimplePlant:
    params: QuadrotorParams = field(default_factory=QuadrotorParams)
    x: np.ndarray = field(default_factory=lambda: np.zeros(12))  # p, v, q, omega
    substeps: int = 4

    def wrench(self, rotors: np.ndarray, t: float, fault: Fault | None) -> tuple[float, np.ndarray]:
        M = self.params.allocation
        w = M @ rotors
        if fault is not None and t >= fault.t_start - 1e-12:
            b = M @ np.array(fault.bias)
            w = np.concatenate([[fault.sigma_T * w[0]], fault.sigma_tau * w[1:]]) + b
        return float(w[0]), w[1:]

    def step(self, rotors: np.ndarray, t: float, dt: float, fault: Fault | None = None) -> tuple[float, np.ndarray]:
        T, tau = self.wrench(rotors, t, fault)
        h = dt / self.substeps
        inertia = self.params.inertia
        x = self.x
        for _ in range(self.substeps):
            k1 = _deriv(x, T, tau, self.params, inertia)
            k2 = _deriv(x + 0.5 * h * k1, T, tau, self.params, inertia)
            k3 = _deriv(x + 0.5 * h * k2, T, tau, self.params, inertia)
            k4 = _deriv(x + h * k3, T, tau, self.params, inertia)
            x = x + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
        self.x = x
        return T, tau


@dataclass(frozen=True)
class Flight:
    t: np.ndarray  # (n,)
    p: np.ndarray  # (n, 3) state at each step, before the step's command
    q: np.ndarray  # (n, 3)
    pd: np.ndarray  # (n, 3) reference at each step
    thrust: np.ndarray  # (n,) applied T
    torque: np.ndarray  # (n, 3) applied tau
    steps: tuple[ControlStep, ...]

    @property
    def error(self) -> np.ndarray:
        return np.linalg.norm(self.p - self.pd, axis=1)

    def rmse(self, t0: float = 0.0, t1: float = np.inf) -> float:
        sel = (self.t >= t0) & (self.t < t1)
        return float(np.sqrt(np.mean(self.error[sel] ** 2)))

    def mpc_stats(self):
        return [s.mpc for s in self.steps if s.outer_updated]


def fly(
    cfg: ControllerConfig | None = None,
    reference: Reference | None = None,
    duration: float = 30.0,
    fault: Fault | None = None,
    p0=(11.0, 0.0, 20.0),
    v0=(0.0, 2.0, 0.0),
) -> Flight:
    """Closed loop: the controller and the simple plant, step k = 0, 1, ... at t = k Delta."""
    cfg = cfg or ControllerConfig.paper()
    reference = reference or PaperSpiral()
    ctrl = DualRateController(cfg, reference)
    plant = SimplePlant(cfg.params)
    plant.x = np.concatenate([p0, v0, np.zeros(6)]).astype(float)
    n = int(round(duration / cfg.dt))
    ts, ps, qs, pds, Ts, taus, steps = [], [], [], [], [], [], []
    for k in range(n):
        x = plant.x
        step = ctrl.step(k, x[0:3], x[3:6], x[6:9], x[9:12])
        t = k * cfg.dt
        T, tau = plant.step(step.rotors, t, cfg.dt, fault)
        ts.append(t)
        ps.append(x[0:3])
        qs.append(x[6:9])
        pds.append(reference.eval(t)[0])
        Ts.append(T)
        taus.append(tau)
        steps.append(step)
    return Flight(np.array(ts), np.array(ps), np.array(qs), np.array(pds), np.array(Ts), np.array(taus), tuple(steps))
