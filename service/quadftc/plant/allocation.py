"""Allocation (2) and the fault model (5) as small pure functions (numpy only).

Used by the runner to inject actuator faults into FMUs that have no fault inputs, by the numpy
reference model, and by the tests. The application order is the one fixed in
quadftc/plant/interface.py::Faults:

    rotor_i  = eff_i * T_i
    [T, tau] = diag(sigma_T, sigma_tau) M rotor + M bias + (sigma_T0, sigma_tau0)

Units: thrusts and biases [N], wrench [N, N m], sigmas [1].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadftc.plant.interface import Faults
from quadftc.types import FloatArray


def sigma_vector(faults: Faults) -> FloatArray:
    """(sigma_T, sigma_tau_x, sigma_tau_y, sigma_tau_z), shape (4,)."""
    return np.concatenate(([faults.sigma_T], np.asarray(faults.sigma_tau, np.float64)))


def sigma0_vector(faults: Faults) -> FloatArray:
    """(sigma_T0 [N], sigma_tau0 [N m]), shape (4,)."""
    return np.concatenate(([faults.sigma_T0], np.asarray(faults.sigma_tau0, np.float64)))


def faulty_wrench(rotor_cmd: FloatArray, faults: Faults, M: FloatArray) -> FloatArray:
    """[T, tau_x, tau_y, tau_z] actually applied for rotor commands T_1..T_4 [N] (eq. (2), (5))."""
    rotor = np.asarray(faults.effectiveness, np.float64) * np.asarray(rotor_cmd, np.float64)
    return sigma_vector(faults) * (M @ rotor) + M @ np.asarray(faults.bias, np.float64) + sigma0_vector(faults)


@dataclass(frozen=True)
class EquivalentFaults:
    """eq. (5) parameters equivalent to a Faults for u = M T_cmd: wrench = A u + a.

    sigma is diag(A) with A = diag(sigma) M diag(eff) M^-1 (A is diagonal when the loss is the
    same on all rotors; otherwise the off-diagonal coupling is not representable in eq. (5) and
    only the diagonal is reported); sigma0 = a = M bias + sigma0. Both shape (4,): [T, tau_x..z].
    """

    sigma: FloatArray
    sigma0: FloatArray


def equivalent_faults(faults: Faults, M: FloatArray) -> EquivalentFaults:
    A = np.diag(sigma_vector(faults)) @ M @ np.diag(np.asarray(faults.effectiveness, np.float64)) @ np.linalg.inv(M)
    return EquivalentFaults(
        sigma=np.diag(A).copy(), sigma0=M @ np.asarray(faults.bias, np.float64) + sigma0_vector(faults)
    )
