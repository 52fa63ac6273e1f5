"""The part of the configuration a generated controller can take at run time, for the CasADi
functions of the controller's step (quadftc.control.*_casadi).

Each function either folds these values in as constants (`Tunable.constants(cfg)`: one function
per configuration, the formulas' numbers exactly the Python loops') or reads them from one extra
input vector `config` (`Tunable.symbols()`: a controller FMU's parameters, set before it starts).
What the MPC's NLP is built from (m, g, lambda_p, Delta, N, Np, the weights) stays folded: the SQP
is generated for it; so does the arm length l (see `mixer_inverse`).
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

import casadi as ca
import numpy as np

from quadftc.control.config import Bounds, ControllerConfig
from quadftc.control.mixer import Mixer


@dataclass(frozen=True)
class Tunable:
    """Floats (folded) or SX symbols (run time); the order of the fields is the `config` vector's."""

    Ixx: Any  # Table 1 [kg m^2]: f_q of (23) and the estimate floor
    Iyy: Any
    Izz: Any
    c_p: Any  # (12), (18e)
    c_q: Any  # (29)
    lambda_q: Any  # (28)
    eps: Any  # (8)
    kappa_p: Any  # (17a)
    kappa_p0: Any  # (17b)
    kappa_q: Any  # (27a-c)
    kappa_q0: Any  # (27d)
    T_bar: Any  # (3a) [N]
    tau_bar: Any  # (3b) [N m]
    q_bar: Any  # (4) [rad]
    sigma_T0_bar: Any  # (6a) [N]
    sigma_tau0_bar: Any  # (6b) [N m]
    adapt: Any  # 1: the adaptive laws on, 0: all kappa = 0
    anti_windup: Any  # 1: the estimates held while the inputs saturate

    @classmethod
    def names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))

    @classmethod
    def values(cls, cfg: ControllerConfig) -> np.ndarray:
        """The `config` vector of `cfg`."""
        p, g, b = cfg.params, cfg.gains, cfg.bounds
        where = {"Ixx": p, "Iyy": p, "Izz": p, "T_bar": b, "tau_bar": b, "q_bar": b}
        where |= {"sigma_T0_bar": b, "sigma_tau0_bar": b}
        own = {"adapt": float(cfg.adapt), "anti_windup": float(cfg.anti_windup)}
        return np.array([own[n] if n in own else float(getattr(where.get(n, g), n)) for n in cls.names()])

    @classmethod
    def constants(cls, cfg: ControllerConfig) -> Tunable:
        return cls(*(float(v) for v in cls.values(cfg)))

    @classmethod
    def symbols(cls) -> tuple[Tunable, ca.SX]:
        vec = ca.SX.sym("config", len(cls.names()))
        return cls(*(vec[i] for i in range(vec.shape[0]))), vec

    @property
    def symbolic(self) -> bool:
        return isinstance(self.Ixx, ca.SX)

    @property
    def kappa(self) -> tuple[Any, Any, Any, Any]:
        """(kappa_p, kappa_p0, kappa_q, kappa_q0) in effect, as ControllerConfig.kappa."""
        k = (self.kappa_p, self.kappa_p0, self.kappa_q, self.kappa_q0)
        if not self.symbolic:
            return k if self.adapt else (0.0, 0.0, 0.0, 0.0)
        a = self.adapt
        return (k[0] * a, k[1] * a, k[2] * a, k[3] * a)

    @property
    def inertia(self) -> Any:
        """(Ixx, Iyy, Izz): numpy when folded (QuadrotorParams.inertia's numbers), else SX."""
        if not self.symbolic:
            return np.array([self.Ixx, self.Iyy, self.Izz])
        return ca.vertcat(self.Ixx, self.Iyy, self.Izz)

    @property
    def uT_halfwidth(self) -> Any:
        """Omega_T of (6a), as Bounds.uT_halfwidth."""
        return Bounds.tightened(self.T_bar, self.sigma_T0_bar)

    @property
    def tau_max(self) -> Any:
        """Omega_tau of (6b), as Bounds.tau_max."""
        return Bounds.tightened(self.tau_bar, self.sigma_tau0_bar)

    def bound_values(self, hover_thrust: float) -> Any:
        """(u_T_min, u_T_max, q_bar^2), the NLP's bound parameters, as mpc.nlp.bound_values."""
        hw = self.uT_halfwidth
        return [hover_thrust - hw, hover_thrust + hw, self.q_bar**2]

    def mixer_inverse(self, cfg: ControllerConfig) -> ca.DM:
        """M^-1 of (2), the Mixer's (numpy's inverse): folded even in a tunable function. An
        inverse of M(l) formed in the generated code rounds differently, and flying the tuned
        profile that difference grew to 1.5e-4 m against the Python run (6e-6 m folded)."""
        return ca.DM(Mixer(cfg.params).matrix_inverse)
