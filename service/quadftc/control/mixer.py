"""Rotor allocation: (u_T, u_tau) -> rotor thrust commands T1..T4 through the inverse of M (2)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from quadftc.params import QuadrotorParams


@dataclass(frozen=True)
class Mixer:
    """[T1, T2, T3, T4] = M^-1 [u_T, u_tau_x, u_tau_y, u_tau_z], M of eq. (2)."""

    params: QuadrotorParams = field(default_factory=QuadrotorParams)
    _M_inv: np.ndarray = field(init=False, repr=False, compare=False)  # M^-1, from params

    def __post_init__(self) -> None:
        M = self.params.allocation
        if abs(np.linalg.det(M)) < 1e-12:
            raise ValueError("Mixer: the allocation matrix M of eq. (2) is singular")
        object.__setattr__(self, "_M_inv", np.linalg.inv(M))

    @property
    def matrix_inverse(self) -> np.ndarray:
        return self._M_inv.copy()

    def rotors(self, u_T: float, u_tau: np.ndarray) -> np.ndarray:
        """Rotor thrusts [N], shape (4,)."""
        u_tau = np.asarray(u_tau, dtype=float)
        if u_tau.shape != (3,):
            raise ValueError(f"Mixer.rotors: u_tau must have shape (3,), got {u_tau.shape}")
        rotors: np.ndarray = self._M_inv @ np.array([float(u_T), u_tau[0], u_tau[1], u_tau[2]])
        return rotors

    def wrench(self, rotors: np.ndarray) -> tuple[float, np.ndarray]:
        """The forward map (2): rotor thrusts -> (T, tau)."""
        w = self.params.allocation @ np.asarray(rotors, dtype=float)
        return float(w[0]), w[1:]
