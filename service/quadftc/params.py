"""The paper's fixed facts, written once: Table 1, the allocation matrix M of eq. (2) and the
sampling set-up of Section 6 (Delta, N, the flight's length).

This module is the single source of truth: the FMU's modelDescription.xml defaults and its C
allocation header are generated from it (see quadftc/plant/fmu_vars.py and fmu_gen.py), and the
controller's configuration, the plants and the buses take their defaults from it, so none of
them can disagree. How each garbled equation is read: docs/paper-notes.md.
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

# Sampling (Section 4.1, values of Section 6.2): the inner (rotation) loop runs every Delta, the
# outer (translation, MPC) loop every N Delta; k Delta is the time of inner step k.
INNER_PERIOD_S = 0.02  # Delta [s]
OUTER_EVERY = 5  # N: inner steps per outer step (N Delta = 0.1 s, the MPC's solve budget)
FLIGHT_S = 30.0  # length of the Section 6 flights [s]

# Allocation (2), [T, tau_x, tau_y, tau_z] = M [T1..T4], with M affine in the arm length l:
# M = ALLOCATION_CONST + l * ALLOCATION_PER_L (layout: docs/paper-notes.md, "Allocation"). The
# yaw row uses l as printed: the paper gives no drag coefficient. The FMU's C header is
# generated from these two tables, so the C model and the controller share one M.
ALLOCATION_CONST: tuple[tuple[float, ...], ...] = (
    (1.0, 1.0, 1.0, 1.0),
    (0.0, 0.0, 0.0, 0.0),
    (0.0, 0.0, 0.0, 0.0),
    (0.0, 0.0, 0.0, 0.0),
)
ALLOCATION_PER_L: tuple[tuple[float, ...], ...] = (
    (0.0, 0.0, 0.0, 0.0),
    (0.0, -1.0, 0.0, 1.0),
    (1.0, 0.0, -1.0, 0.0),
    (-1.0, 1.0, -1.0, 1.0),
)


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
        """M of eq. (2): [T, tau_x, tau_y, tau_z] = M [T1..T4], shape (4, 4); see ALLOCATION_PER_L.

        Every entry is c or +-l exactly (c + 0 l, 0 + +-1 l), the same numbers the C model forms."""
        return np.array(ALLOCATION_CONST) + self.l * np.array(ALLOCATION_PER_L)
