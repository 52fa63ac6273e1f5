"""Where each quantity sits in the NLP's decision vector z and parameter vector p: the one place
that knows the offsets (the symbolic NLP, the solver's packing and the benchmark all read them
here).

    z = [q_0, ..., q_{Np-1}, u_T,0, ..., u_T,Np-1]                  (3 Np + Np)
    p = [e_p, e_v, sigma_p, sigma_p0, s_hat, rhs, p_ddot_d,0..Np-1, u_T_min, u_T_max, q_bar^2]
         3    3    1        3         3      1    3 Np               1        1        1

The last three are the bounds (18d): run-time parameters, so one generated solver serves every
T_bar, sigma_T0_bar and q_bar.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

NQ = 3  # attitude variables per interval (yaw included)


@dataclass(frozen=True)
class Layout:
    Np: int
    # derived from Np once (the solver reads them on every solve)
    nq: int = field(init=False, compare=False)  # attitude variables over the horizon; the thrusts follow them
    nz: int = field(init=False, compare=False)
    ng: int = field(init=False, compare=False)  # g(z, p): ||q_j||^2 for each interval, then the scaled (18e)
    thrusts: slice = field(init=False, compare=False)  # u_T,0 .. u_T,Np-1 in z
    u_T_min: int = field(init=False, compare=False)  # m g - (T_bar - sigma_T0_bar), the lower thrust bound (6a) [N]
    u_T_max: int = field(init=False, compare=False)  # m g + (T_bar - sigma_T0_bar) [N]
    q_bar_sq: int = field(init=False, compare=False)  # q_bar^2, the bound on ||q_j||^2 (4)
    n_p: int = field(init=False, compare=False)

    # parameter vector, fixed offsets
    e_p: ClassVar[slice] = slice(0, 3)  # (18c) position error [m]
    e_v: ClassVar[slice] = slice(3, 6)  # (18c) velocity error [m/s]
    sigma_p: ClassVar[int] = 6  # estimate [kg]
    sigma_p0: ClassVar[slice] = slice(7, 10)  # estimate [m/s^2]
    s_hat: ClassVar[slice] = slice(10, 13)  # s_p / ||s_p||, the direction of (18e)
    rhs: ClassVar[int] = 13  # right-hand side of the scaled (18e)
    _PDD: ClassVar[int] = 14  # p_ddot_d of interval 0, then the others

    def __post_init__(self) -> None:
        Np = self.Np
        derived = {"nq": NQ * Np, "nz": (NQ + 1) * Np, "ng": Np + 1, "thrusts": slice(NQ * Np, (NQ + 1) * Np)}
        bounds = self._PDD + 3 * Np
        derived |= {"u_T_min": bounds, "u_T_max": bounds + 1, "q_bar_sq": bounds + 2, "n_p": bounds + 3}
        for name, value in derived.items():
            object.__setattr__(self, name, value)

    def q(self, j: int) -> slice:
        """q_j, the attitude of interval j, in z."""
        return slice(NQ * j, NQ * j + NQ)

    def u_T(self, j: int) -> int:
        """u_T,j, the thrust of interval j, in z."""
        return self.nq + j

    def pdd(self, j: int) -> slice:
        """p_ddot_d at the start of interval j [m/s^2], in p."""
        return slice(self._PDD + 3 * j, self._PDD + 3 * j + 3)

    def pack(
        self,
        e_p: np.ndarray,
        e_v: np.ndarray,
        sigma_p: float,
        sigma_p0: np.ndarray,
        s_hat: np.ndarray,
        rhs: float,
        pdd: np.ndarray,
        bounds: np.ndarray,
    ) -> np.ndarray:
        """The parameter vector; `bounds` is (u_T_min, u_T_max, q_bar^2)."""
        return np.concatenate([e_p, e_v, [sigma_p], sigma_p0, s_hat, [rhs], pdd.ravel(), bounds])
