"""The controller's test plant: quadftc.plant.reference (the one numpy model of eq. (1), (2),
(5)) with the paper's fault switched on at a time, for developing and testing the controller
without the FMU (the integration tests repeat the figures on the real FMU).

RK4 with `substeps` steps per controller period, rotor commands held (zero-order hold).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from quadftc.codegen import SOLVERS
from quadftc.control.config import ControllerConfig
from quadftc.control.controller import ControlStep, DualRateController
from quadftc.control.reference import PaperSpiral, Reference
from quadftc.params import FLIGHT_S, INNER_PERIOD_S, QuadrotorParams
from quadftc.plant.interface import Faults
from quadftc.plant.reference import ReferenceOptions, ReferencePlant


@dataclass(frozen=True)
class Fault:
    """From t_start on: T = sigma_T (M rotors)_T + (M bias)_T, tau = sigma_tau (M rotors)_tau + (M bias)_tau."""

    t_start: float = 15.0
    sigma_T: float = 0.9
    sigma_tau: float = 0.9
    bias: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 1.0)  # [N] per rotor

    def at(self, t: float) -> Faults:
        """The plant's fault inputs at time t [s] (healthy before t_start)."""
        if t < self.t_start - 1e-12:
            return Faults()
        return Faults(bias=np.array(self.bias, float), sigma_T=self.sigma_T, sigma_tau=np.full(3, self.sigma_tau))


PAPER_FAULT = Fault()


@dataclass
class SimplePlant:
    """ReferencePlant with x = [p, v, q, omega] settable; the paper's model, no realism options.
    step() takes a dt that is a multiple of dt / substeps."""

    params: QuadrotorParams = field(default_factory=QuadrotorParams)
    dt: float = INNER_PERIOD_S  # controller period [s]
    substeps: int = 4

    def __post_init__(self) -> None:
        self._plant = ReferencePlant(self.params, ReferenceOptions(h=self.dt / self.substeps))

    @property
    def x(self) -> np.ndarray:
        return self._plant.x

    @x.setter
    def x(self, value: np.ndarray) -> None:
        self._plant.x = np.asarray(value, float)

    def wrench(self, rotors: np.ndarray, t: float, fault: Fault | None) -> tuple[float, np.ndarray]:
        faults = Faults() if fault is None else fault.at(t)
        w = self._plant.applied_wrench(rotors, faults)
        return float(w[0]), w[1:]

    def step(self, rotors: np.ndarray, t: float, dt: float, fault: Fault | None = None) -> tuple[float, np.ndarray]:
        faults = Faults() if fault is None else fault.at(t)
        w = self._plant.applied_wrench(rotors, faults)
        self._plant.step(rotors, dt, faults)
        return float(w[0]), w[1:]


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
    duration: float = FLIGHT_S,
    fault: Fault | None = None,
    p0=(11.0, 0.0, 20.0),
    v0=(0.0, 2.0, 0.0),
) -> Flight:
    """Closed loop: the controller and the simple plant, step k = 0, 1, ... at t = k Delta."""
    cfg = cfg or ControllerConfig.paper()
    reference = reference or PaperSpiral()
    ctrl = DualRateController(cfg, reference, solvers=SOLVERS)
    plant = SimplePlant(cfg.params, cfg.dt)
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
