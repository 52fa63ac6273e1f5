"""Physical parameters of the quadrotor: Table 1 of the paper, written once.

This table is the single source of truth: the FMU's modelDescription.xml defaults are generated
from it (see quadftc/plant/fmu_vars.py) and the controller's configuration takes its defaults
from it, so the two can never disagree.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ParamSpec:
    name: str
    default: float
    unit: str
    description: str


# Table 1 (Section 6.1).
TABLE1: tuple[ParamSpec, ...] = (
    ParamSpec("l", 0.30486, "m", "distance from the rotors to the centre of mass"),
    ParamSpec("m", 2.618, "kg", "mass of the quadrotor"),
    ParamSpec("g", 9.81, "m/s2", "gravitational acceleration"),
    ParamSpec("Ixx", 0.043467, "kg.m2", "moment of inertia about e_x"),
    ParamSpec("Iyy", 0.043467, "kg.m2", "moment of inertia about e_y"),
    ParamSpec("Izz", 0.063267, "kg.m2", "moment of inertia about e_z"),
)
_DEFAULTS = {p.name: p.default for p in TABLE1}


@dataclass(frozen=True)
class QuadrotorParams:
    """Rigid-body parameters of eq. (1)-(2). Units: m [kg], l [m], g [m/s^2], I* [kg m^2]."""

    m: float = _DEFAULTS["m"]
    l: float = _DEFAULTS["l"]
    g: float = _DEFAULTS["g"]
    Ixx: float = _DEFAULTS["Ixx"]
    Iyy: float = _DEFAULTS["Iyy"]
    Izz: float = _DEFAULTS["Izz"]

    @property
    def inertia(self) -> np.ndarray:
        """Diagonal of I [kg m^2], shape (3,)."""
        return np.array([self.Ixx, self.Iyy, self.Izz])

    @property
    def hover_thrust(self) -> float:
        """m g [N]."""
        return self.m * self.g

    @property
    def allocation(self) -> np.ndarray:
        """M of eq. (2): [T, tau_x, tau_y, tau_z] = M [T1..T4]; layout as read in paper-notes."""
        l = self.l
        return np.array(
            [
                [1.0, 1.0, 1.0, 1.0],
                [0.0, -l, 0.0, l],
                [l, 0.0, -l, 0.0],
                [-l, l, -l, l],  # yaw row uses l as printed (no drag coefficient given)
            ]
        )
