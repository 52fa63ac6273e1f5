"""The built-in Quadrotor FMU's variables: the ONE table both modelDescription.xml and the C
header of value references and start values (variables.h) are generated from (fmu_gen.py).

Table 1 defaults come from quadftc/params.py::TABLE1, so the FMU, the controller and the Python
reference model cannot disagree. Value references are the row index (assigned here, in order);
anyone outside the generated files resolves variables by name, never by a hard-coded number.
Units follow the FMI convention ("N.m", "kg.m2"); every unit used must be in UNITS.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Literal

from quadftc.params import TABLE1

# calculatedParameter: a fixed value the FMU reports but takes from its build, not from the master
Causality = Literal["parameter", "calculatedParameter", "input", "output"]
Variability = Literal["fixed", "tunable", "continuous", "discrete"]
VarType = Literal["Real", "Integer", "Boolean"]


@dataclass(frozen=True)
class FmuVar:
    """One scalar FMU variable. start is None for calculated outputs."""

    name: str
    vr: int
    causality: Causality
    variability: Variability
    start: float | int | bool | None
    unit: str
    description: str
    type: VarType = "Real"

    @property
    def c_name(self) -> str:
        """The C enum name of its value reference in variables.h."""
        return "vr_" + re.sub(r"\W", "_", self.name)


# SI base-unit exponents of every unit the tables may use (FMI 2.0 <UnitDefinitions>).
UNITS: dict[str, dict[str, int]] = {
    "1": {},
    "s": {"s": 1},
    "m": {"m": 1},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
    "kg": {"kg": 1},
    "kg/s": {"kg": 1, "s": -1},
    "kg.m2": {"kg": 1, "m": 2},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "N.s/m": {"kg": 1, "s": -1},
    "deg": {"rad": 1},  # used by test FMUs; factor below
    "mm": {"m": 1},
    "ms": {"s": 1},
    "1/s": {"s": -1},
}
UNIT_FACTORS: dict[str, float] = {"deg": 3.141592653589793 / 180.0, "mm": 1e-3, "ms": 1e-3}

# (name, causality, variability, start, unit, description, type); vr assigned by position.
Row = (
    tuple[str, Causality, Variability, float | int | bool | None, str, str]
    | tuple[str, Causality, Variability, float | int | bool | None, str, str, VarType]
)


def make_table(rows: list[Row]) -> tuple[FmuVar, ...]:
    """Number the rows (vr = index) and check the table; raises ValueError on a bad table."""
    table = tuple(FmuVar(r[0], i, r[1], r[2], r[3], r[4], r[5], *(r[6:] or ("Real",))) for i, r in enumerate(rows))
    check_table(table)
    return table


def check_table(table: tuple[FmuVar, ...]) -> None:
    names = [v.name for v in table]
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        raise ValueError(f"duplicate FMU variable names: {sorted(dup)}")
    c_names = [v.c_name for v in table]
    if len(set(c_names)) != len(c_names):
        raise ValueError("two FMU variable names map to the same C identifier")
    for i, v in enumerate(table):
        if v.vr != i:
            raise ValueError(f"{v.name}: value reference {v.vr} must equal its row index {i}")
        if v.unit not in UNITS:
            raise ValueError(f"{v.name}: unit {v.unit!r} is not in fmu_vars.UNITS")
        if (v.start is None) != (v.causality == "output"):
            raise ValueError(f"{v.name}: inputs and parameters need a start value, outputs are calculated")
        if v.causality == "input" and v.variability != "continuous":
            raise ValueError(f"{v.name}: inputs are continuous Reals here")
        if v.causality in ("parameter", "calculatedParameter") and v.variability not in ("fixed", "tunable"):
            raise ValueError(f"{v.name}: parameters are fixed or tunable")
        if v.type != "Real" and v.variability == "continuous":
            raise ValueError(f"{v.name}: only Reals may be continuous")


def _vec3(prefix: str, causality: Causality, start: float | None, unit: str, what: str, suffix: str = "") -> list[Row]:
    variability: Variability = "fixed" if causality == "parameter" else "continuous"
    return [(f"{prefix}{a}{suffix}", causality, variability, start, unit, f"{what}, {a} component") for a in "xyz"]


def _quadrotor_rows() -> list[Row]:
    rows: list[Row] = []
    # Parameters: Table 1 (Section 6.1), then the solver and the realism options (all off).
    for p in TABLE1:
        rows.append((p.name, "parameter", "fixed", p.default, p.unit, f"{p.description} (Table 1)"))
    rows += [
        ("h", "parameter", "fixed", 1e-3, "s", "internal fixed RK4 step"),
        ("tau_motor", "parameter", "fixed", 0.0, "s", "first-order motor lag time constant (0 = off)"),
        ("drag", "parameter", "fixed", 0.0, "N.s/m", "linear drag coefficient, force -drag*v inertial (0 = off)"),
        (
            "full_kinematics",
            "parameter",
            "fixed",
            False,
            "1",
            "use q' = W(q) omega (ZYX Euler rates) instead of the paper's q' = omega",
            "Boolean",
        ),
        ("m_min", "parameter", "fixed", 0.1, "kg", "lower clamp of the mass when mass_rate < 0"),
    ]
    rows += _vec3("p0_", "parameter", 0.0, "m", "initial position (inertial)")
    rows += _vec3("v0_", "parameter", 0.0, "m/s", "initial velocity (inertial)")
    rows += [
        ("phi0", "parameter", "fixed", 0.0, "rad", "initial roll angle"),
        ("theta0", "parameter", "fixed", 0.0, "rad", "initial pitch angle"),
        ("psi0", "parameter", "fixed", 0.0, "rad", "initial yaw angle"),
    ]
    rows += _vec3("omega0_", "parameter", 0.0, "rad/s", "initial angular velocity (body)")
    # Inputs: rotor thrust commands of eq. (2), then faults (Faults docstring order) and disturbances.
    rows += [(f"T{i}", "input", "continuous", 0.0, "N", f"thrust command of rotor {i}") for i in range(1, 5)]
    rows += [
        (f"eff_{i}", "input", "continuous", 1.0, "1", f"effectiveness of rotor {i} (1 = healthy)") for i in range(1, 5)
    ]
    rows += [(f"bias_{i}", "input", "continuous", 0.0, "N", f"additive thrust bias of rotor {i}") for i in range(1, 5)]
    rows.append(("sigma_T", "input", "continuous", 1.0, "1", "multiplicative thrust fault sigma_T of eq. (5)"))
    rows += _vec3("sigma_tau_", "input", 1.0, "1", "multiplicative torque fault sigma_tau of eq. (5)")
    rows.append(("sigma_T0", "input", "continuous", 0.0, "N", "additive thrust fault sigma_T0 of eq. (5)"))
    rows += _vec3("sigma_tau0_", "input", 0.0, "N.m", "additive torque fault sigma_tau0 of eq. (5)")
    rows += _vec3("wind_", "input", 0.0, "N", "external force (wind), inertial")
    rows.append(("mass_rate", "input", "continuous", 0.0, "kg/s", "mass rate; inertia scales with the mass"))
    # Outputs: state of eq. (1), applied wrench, true equivalent fault parameters, mass.
    rows += _vec3("p_", "output", None, "m", "position (inertial)")
    rows += _vec3("v_", "output", None, "m/s", "velocity (inertial)")
    rows += [
        ("phi", "output", "continuous", None, "rad", "roll angle"),
        ("theta", "output", "continuous", None, "rad", "pitch angle"),
        ("psi", "output", "continuous", None, "rad", "yaw angle"),
    ]
    rows += _vec3("omega_", "output", None, "rad/s", "angular velocity (body)")
    rows.append(("thrust", "output", "continuous", None, "N", "applied total thrust T after faults"))
    rows += _vec3("torque_", "output", None, "N.m", "applied torque after faults")
    rows.append(
        (
            "sigma_T_eq",
            "output",
            "continuous",
            None,
            "1",
            "true equivalent sigma_T: diagonal of diag(sigma) M diag(eff) M^-1",
        )
    )
    rows += _vec3("sigma_tau_", "output", None, "1", "true equivalent sigma_tau (diagonal part)", suffix="_eq")
    rows.append(("sigma_T0_eq", "output", "continuous", None, "N", "true equivalent sigma_T0: (M bias)_T + sigma_T0"))
    rows += _vec3("sigma_tau0_", "output", None, "N.m", "true equivalent sigma_tau0: M bias + sigma_tau0", suffix="_eq")
    rows.append(("mass", "output", "continuous", None, "kg", "current mass"))
    return rows


QUADROTOR_VARIABLES: tuple[FmuVar, ...] = make_table(_quadrotor_rows())
QUADROTOR_IDENTIFIER = "Quadrotor"
