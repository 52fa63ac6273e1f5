"""The plant interface every participant speaks: what goes in, what comes out, what can break.

Plain frozen dataclasses of numpy arrays; no FMI or transport here, so the controller and the
buses can depend on it without importing fmpy.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from quadftc.types import FloatArray


def _vec(n: int, value: float) -> FloatArray:
    return np.full(n, float(value))


@dataclass(frozen=True)
class InitialState:
    """Initial condition of eq. (1). p [m], v [m/s] inertial, q = (phi, theta, psi) [rad], omega [rad/s]."""

    p: FloatArray = field(default_factory=lambda: _vec(3, 0.0))
    v: FloatArray = field(default_factory=lambda: _vec(3, 0.0))
    q: FloatArray = field(default_factory=lambda: _vec(3, 0.0))
    omega: FloatArray = field(default_factory=lambda: _vec(3, 0.0))


@dataclass(frozen=True)
class Faults:
    """Actuator faults and disturbances, applied as (per docs/paper-notes.md, eq. (5) and (2)):

        rotor_i   = effectiveness_i * T_i,cmd                          (rotor-level loss)
        [T, tau]  = diag(sigma_T, sigma_tau) M rotor + M bias + (sigma_T0, sigma_tau0)

    so that the paper's fault (+1 N on rotors 1 and 4, 10 % loss on forces and torques) is
    bias = (1, 0, 0, 1), sigma_T = sigma_tau = 0.9, giving T = 0.9 u_T + 2 N.
    Units: bias [N], sigma_T0 [N], sigma_tau0 [N m], wind [N] (inertial force), mass_rate [kg/s].
    """

    effectiveness: FloatArray = field(default_factory=lambda: _vec(4, 1.0))
    bias: FloatArray = field(default_factory=lambda: _vec(4, 0.0))
    sigma_T: float = 1.0
    sigma_tau: FloatArray = field(default_factory=lambda: _vec(3, 1.0))
    sigma_T0: float = 0.0
    sigma_tau0: FloatArray = field(default_factory=lambda: _vec(3, 0.0))
    wind: FloatArray = field(default_factory=lambda: _vec(3, 0.0))
    mass_rate: float = 0.0

    def key(self) -> tuple[bytes, bytes, float, bytes, float, bytes, bytes, float]:
        """A hashable, exact identity of the fault inputs (to act only when they change)."""

        def arr(x: npt.ArrayLike) -> bytes:
            return np.asarray(x, float).tobytes()

        return (
            arr(self.effectiveness),
            arr(self.bias),
            float(self.sigma_T),
            arr(self.sigma_tau),
            float(self.sigma_T0),
            arr(self.sigma_tau0),
            arr(self.wind),
            float(self.mass_rate),
        )

    def is_healthy(self) -> bool:
        """True when nothing is faulted or disturbed (== Faults(); dataclass == fails on arrays)."""
        return (
            bool(np.all(np.asarray(self.effectiveness) == 1.0))
            and not np.any(self.bias)
            and self.sigma_T == 1.0
            and bool(np.all(np.asarray(self.sigma_tau) == 1.0))
            and self.sigma_T0 == 0.0
            and not np.any(self.sigma_tau0)
            and not np.any(self.wind)
            and self.mass_rate == 0.0
        )


@dataclass(frozen=True)
class PlantState:
    """One sample of the plant at step k (time t = k * dt).

    p [m], v [m/s], q [rad], omega [rad/s]; thrust [N] and torque [N m] are the wrench actually
    applied after faults; sigma_* are the true equivalent wrench-level fault parameters of eq. (5)
    (diagonal part where a rotor-level loss couples axes); mass [kg] the current mass.
    """

    k: int
    t: float
    p: FloatArray
    v: FloatArray
    q: FloatArray
    omega: FloatArray
    thrust: float = float("nan")
    torque: FloatArray = field(default_factory=lambda: _vec(3, float("nan")))
    sigma_T: float = float("nan")
    sigma_tau: FloatArray = field(default_factory=lambda: _vec(3, float("nan")))
    sigma_T0: float = float("nan")
    sigma_tau0: FloatArray = field(default_factory=lambda: _vec(3, float("nan")))
    mass: float = float("nan")


class PlantError(RuntimeError):
    """A plant could not be loaded, set up or stepped. Carries what failed."""


class FMICallError(PlantError):
    """An FMI call returned a status other than OK."""

    def __init__(self, call: str, status: str, detail: str = ""):
        self.call = call
        self.status = status
        super().__init__(f"FMI call {call} returned {status}" + (f": {detail}" if detail else ""))


class MappingError(PlantError):
    """An FMU lacks a signal the plant interface needs, or a mapping file is malformed."""
