"""The plant interface's named standard signals and their mapping onto an FMU's variables.

A plant takes either rotor thrust commands (T1..T4 [N]) or a wrench (T [N], tau_x..z [N m]) and
must give the state of eq. (1): p_x..z [m], v_x..z [m/s], phi, theta, psi [rad],
omega_x..z [rad/s]. Everything else is optional: fault and disturbance inputs, the applied
wrench and the true equivalent fault parameters as outputs, the initial state and Table 1 as
parameters. The standard names are the built-in Quadrotor FMU's variable names, so it needs no
mapping (identity).

Mapping file (TOML, or JSON with the same structure), one entry per standard signal:

    [signals]
    T     = "F.lift"                                  # FMU variable name, same units
    p_x   = { variable = "pos.x_mm", scale = 0.001 }  # FMU in mm
    p_z   = { variable = "alt_msl", offset = -100.0 } # FMU altitude above sea level
    phi   = { variable = "att.roll_deg", scale = 0.017453292519943295 }

scale and offset convert FMU units to standard units in both directions:
standard = scale * fmu + offset (so an input is sent as fmu = (standard - offset) / scale).
With a mapping file only the listed signals are mapped; unknown signal names, unknown FMU
variables, non-Real variables and wrong causalities are refused at load with a MappingError that
names them, as is an FMU lacking a required signal.

An optional table `parameters` gives Table 1 parameters (m, l, g, Ixx, Iyy, Izz) values in
standard units, which the runner sets into the FMU's mapped parameters at every start (a
mapping of only `parameters` applies them to an FMU of standard names):

    [parameters]
    m = 2.7489                                        # kg; needs m mapped in [signals]
"""

from __future__ import annotations

import json
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Literal

from quadftc.params import TABLE1
from quadftc.plant.interface import MappingError

if TYPE_CHECKING:  # fmpy loads only where an FMU is flown
    from fmpy.model_description import ModelDescription, ModelVariable


def _xyz(prefix: str, suffix: str = "") -> tuple[str, ...]:
    return tuple(f"{prefix}{a}{suffix}" for a in "xyz")


ROTOR_COMMANDS = ("T1", "T2", "T3", "T4")
WRENCH_COMMANDS = ("T", "tau_x", "tau_y", "tau_z")
STATE = (*_xyz("p_"), *_xyz("v_"), "phi", "theta", "psi", *_xyz("omega_"))
APPLIED_WRENCH = ("thrust", *_xyz("torque_"))
EQUIVALENT_FAULTS = ("sigma_T_eq", *_xyz("sigma_tau_", "_eq"), "sigma_T0_eq", *_xyz("sigma_tau0_", "_eq"))
MASS = ("mass",)
ROTOR_FAULTS = (*(f"eff_{i}" for i in range(1, 5)), *(f"bias_{i}" for i in range(1, 5)))
WRENCH_FAULTS = ("sigma_T", *_xyz("sigma_tau_"), "sigma_T0", *_xyz("sigma_tau0_"))
WIND = _xyz("wind_")
MASS_RATE = ("mass_rate",)
INITIAL_STATE = (*_xyz("p0_"), *_xyz("v0_"), "phi0", "theta0", "psi0", *_xyz("omega0_"))
PARAMETERS = tuple(p.name for p in TABLE1)

_INPUTS = (*ROTOR_COMMANDS, *WRENCH_COMMANDS, *ROTOR_FAULTS, *WRENCH_FAULTS, *WIND, *MASS_RATE)
_OUTPUTS = (*STATE, *APPLIED_WRENCH, *EQUIVALENT_FAULTS, *MASS)
_PARAMS = (*INITIAL_STATE, *PARAMETERS)
ALL_SIGNALS = (*_INPUTS, *_OUTPUTS, *_PARAMS)
REAL_TYPES = ("Real", "Float64")  # a real variable in FMI 2.0 and in FMI 3.0
_ALLOWED_CAUSALITY = {
    **{s: ("input",) for s in _INPUTS},
    **{s: ("output", "local") for s in _OUTPUTS},
    **{s: ("parameter",) for s in _PARAMS},
}


@dataclass(frozen=True)
class SignalMap:
    """One standard signal -> FMU variable; standard = scale * fmu + offset."""

    signal: str
    variable: str
    scale: float = 1.0
    offset: float = 0.0


@dataclass(frozen=True)
class Mapping:
    """A set of SignalMaps, or the identity (every standard name the FMU has, as is)."""

    signals: tuple[SignalMap, ...] = ()
    identity: bool = False
    source: str = "<mapping>"
    # Table 1 parameters (PARAMETERS) in standard units that the runner sets into the FMU at
    # every start: the vehicle the plant flies, and the controller models, when not the FMU's own
    parameters: tuple[tuple[str, float], ...] = ()

    @classmethod
    def identity_mapping(cls) -> Mapping:
        return cls(identity=True, source="identity (standard names)")

    @classmethod
    def load(cls, path: str | Path) -> Mapping:
        """Read a TOML (.toml) or JSON (.json) mapping file."""
        path = Path(path)
        try:
            text = path.read_text(encoding="utf-8")
            if path.suffix.lower() == ".json":
                data = json.loads(text)
            elif path.suffix.lower() == ".toml":
                data = tomllib.loads(text)
            else:
                raise MappingError(f"mapping file {path}: use a .toml or .json file")
        except (OSError, ValueError) as e:  # JSONDecodeError and TOMLDecodeError are ValueErrors
            raise MappingError(f"mapping file {path}: cannot read it: {e}") from e
        return cls.from_dict(data, source=str(path))

    @classmethod
    def from_dict(cls, data: object, source: str = "<mapping>") -> Mapping:
        where = f"mapping {source}"
        if isinstance(data, dict) and "parameters" in data and set(data) <= {"parameters", "description"}:
            # parameter values for an FMU of standard names
            return cls(identity=True, source=source, parameters=_parameters(data["parameters"], where))
        if not isinstance(data, dict) or not isinstance(data.get("signals"), dict):
            raise MappingError(f"{where}: expected a table 'signals' of standard signal -> FMU variable")
        extra = set(data) - {"signals", "description", "parameters"}
        if extra:
            raise MappingError(f"{where}: unknown top-level keys {sorted(extra)}")
        parameters = _parameters(data.get("parameters", {}), where)
        problems: list[str] = []
        maps: list[SignalMap] = []
        for signal, entry in data["signals"].items():
            if signal not in _ALLOWED_CAUSALITY:
                problems.append(f"unknown standard signal {signal!r}")
                continue
            if isinstance(entry, str):
                entry = {"variable": entry}
            if not isinstance(entry, dict) or not isinstance(entry.get("variable"), str):
                problems.append(f"{signal}: expected a variable name or {{variable = ..., scale = ..., offset = ...}}")
                continue
            unknown = set(entry) - {"variable", "scale", "offset"}
            if unknown:
                problems.append(f"{signal}: unknown keys {sorted(unknown)}")
                continue
            scale, offset = entry.get("scale", 1.0), entry.get("offset", 0.0)
            if (
                not all(
                    isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
                    for x in (scale, offset)
                )
                or scale == 0
            ):
                problems.append(f"{signal}: scale must be a finite non-zero number and offset finite")
                continue
            maps.append(SignalMap(signal, entry["variable"], float(scale), float(offset)))
        if problems:
            raise MappingError(f"{where}: " + "; ".join(problems) + f". Standard signals: {', '.join(ALL_SIGNALS)}")
        return cls(signals=tuple(maps), source=source, parameters=parameters)


def _parameters(data: object, where: str) -> tuple[tuple[str, float], ...]:
    """The mapping's `parameters` table: Table 1 names -> finite positive numbers."""
    if not isinstance(data, dict):
        raise MappingError(f"{where}: 'parameters' must be a table of Table 1 parameter -> value")
    problems = [f"unknown parameter {k!r}" for k in data if k not in PARAMETERS]
    problems += [
        f"parameter {k}: must be a finite positive number"
        for k, v in data.items()
        if k in PARAMETERS
        and not (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0)
    ]
    if problems:
        raise MappingError(f"{where}: " + "; ".join(problems) + f". Parameters: {', '.join(PARAMETERS)}")
    return tuple((k, float(v)) for k, v in data.items())


@dataclass(frozen=True)
class Bound:
    """A standard signal resolved against one FMU: value reference and unit conversion."""

    signal: str
    variable: str
    vr: int
    scale: float
    offset: float


Group = tuple[Bound, ...]


@dataclass(frozen=True)
class Binding:
    """What one FMU offers the plant interface. Optional groups are None when absent."""

    fmu: str
    mapping: str
    mode: Literal["rotor", "wrench"]
    commands: Group  # ROTOR_COMMANDS or WRENCH_COMMANDS order
    state: Group  # STATE order
    applied_wrench: Group | None
    equivalent_faults: Group | None
    mass: Group | None
    rotor_faults: Group | None
    wrench_faults: Group | None
    wind: Group | None
    mass_rate: Group | None
    initial: tuple[Bound | None, ...]  # INITIAL_STATE order, each optional
    parameters: tuple[Bound | None, ...]  # PARAMETERS (Table 1) order, each optional
    stated: tuple[tuple[str, float], ...] = ()  # the mapping's parameter values, set at every start

    def missing_disturbance_inputs(self) -> tuple[str, ...]:
        """The disturbances (Faults fields "wind", "mass_rate") this FMU has no inputs for: the
        runner can form rotor and wrench faults itself, but an external force or a changing mass
        only the model can take."""
        return tuple(name for name, group in (("wind", self.wind), ("mass_rate", self.mass_rate)) if group is None)

    def missing_initial_state(self) -> tuple[str, ...]:
        """The initial-state signals (INITIAL_STATE) this FMU has no parameters for: a run can
        only start where its start values put it (zero, unless the FMU says otherwise)."""
        return tuple(s for s, b in zip(INITIAL_STATE, self.initial) if b is None)


def _fits(signal: str, var: ModelVariable) -> bool:
    return var.type in REAL_TYPES and var.causality in _ALLOWED_CAUSALITY[signal]


def _resolve_identity(variables: dict[str, ModelVariable]) -> dict[str, Bound]:
    """Every standard signal the FMU has under its own name; a same-named variable of the wrong
    kind is simply not that signal."""
    resolved: dict[str, Bound] = {}
    for s in ALL_SIGNALS:
        var = variables.get(s)
        if var is not None and _fits(s, var):
            resolved[s] = Bound(s, s, var.valueReference, 1.0, 0.0)
    return resolved


def _resolve_mapped(variables: dict[str, ModelVariable], mapping: Mapping, problems: list[str]) -> dict[str, Bound]:
    """The signals of a mapping file; a variable mapped twice or missing or of the wrong kind is
    a problem."""
    targets: dict[str, list[str]] = {}
    for m in mapping.signals:
        targets.setdefault(m.variable, []).append(m.signal)
    problems += [
        f"variable {v!r} is mapped to more than one signal ({', '.join(s)})" for v, s in targets.items() if len(s) > 1
    ]
    resolved: dict[str, Bound] = {}
    for m in mapping.signals:
        var = variables.get(m.variable)
        if var is None:
            problems.append(f"{m.signal} -> {m.variable!r}: no such variable")
        elif not _fits(m.signal, var):
            problems.append(
                f"{m.signal} -> {m.variable!r}: is a {var.causality} {var.type}, "
                f"needs a Real {' or '.join(_ALLOWED_CAUSALITY[m.signal])}"
            )
        else:
            resolved[m.signal] = Bound(m.signal, m.variable, var.valueReference, m.scale, m.offset)
    return resolved


def _command_mode(resolved: dict[str, Bound], problems: list[str]) -> Literal["rotor", "wrench"]:
    """Rotor thrusts if the FMU takes them (or takes neither), else a wrench."""
    rotor = all(s in resolved for s in ROTOR_COMMANDS)
    wrench = all(s in resolved for s in WRENCH_COMMANDS)
    if not (rotor or wrench):
        problems.append(
            "missing command inputs: needs rotor thrusts "
            f"{', '.join(s for s in ROTOR_COMMANDS if s not in resolved) or '-'} "
            f"or a wrench {', '.join(s for s in WRENCH_COMMANDS if s not in resolved) or '-'}"
        )
    return "rotor" if rotor or not wrench else "wrench"


def _group(resolved: dict[str, Bound], signals: tuple[str, ...], label: str, problems: list[str]) -> Group | None:
    """An optional group: all of it or none of it (a partial one is a problem)."""
    have = [s for s in signals if s in resolved]
    if not have:
        return None
    if len(have) < len(signals):
        problems.append(f"{label} partially mapped: missing {', '.join(s for s in signals if s not in resolved)}")
        return None
    return tuple(resolved[s] for s in signals)


def _optional_groups(resolved: dict[str, Bound], problems: list[str]) -> dict[str, Group | None]:
    """The Binding's optional groups, by field name."""
    return {
        "applied_wrench": _group(resolved, APPLIED_WRENCH, "applied wrench outputs", problems),
        "equivalent_faults": _group(resolved, EQUIVALENT_FAULTS, "equivalent fault outputs", problems),
        "mass": _group(resolved, MASS, "mass output", problems),
        "rotor_faults": _group(resolved, ROTOR_FAULTS, "rotor fault inputs", problems),
        "wrench_faults": _group(resolved, WRENCH_FAULTS, "wrench fault inputs", problems),
        "wind": _group(resolved, WIND, "wind inputs", problems),
        "mass_rate": _group(resolved, MASS_RATE, "mass rate input", problems),
    }


def bind(model_description: ModelDescription, mapping: Mapping) -> Binding:
    """Resolve `mapping` against an fmpy ModelDescription; MappingError lists every problem."""
    name = getattr(model_description, "modelName", "?")
    variables = {v.name: v for v in model_description.modelVariables}
    problems: list[str] = []
    resolved = _resolve_identity(variables) if mapping.identity else _resolve_mapped(variables, mapping, problems)
    mode = _command_mode(resolved, problems)
    missing_state = [s for s in STATE if s not in resolved]
    if missing_state:
        problems.append(f"missing state outputs: {', '.join(missing_state)}")
    optional = _optional_groups(resolved, problems)
    problems += [
        f"parameters: {k} is given a value but the FMU has no parameter mapped to it (map {k} in signals)"
        for k, _ in mapping.parameters
        if k not in resolved
    ]
    if problems:
        raise MappingError(f"FMU {name!r} (mapping: {mapping.source}): " + "; ".join(problems))
    return Binding(
        fmu=name,
        mapping=mapping.source,
        mode=mode,
        commands=tuple(resolved[s] for s in (ROTOR_COMMANDS if mode == "rotor" else WRENCH_COMMANDS)),
        state=tuple(resolved[s] for s in STATE),
        initial=tuple(resolved.get(s) for s in INITIAL_STATE),
        parameters=tuple(resolved.get(s) for s in PARAMETERS),
        stated=mapping.parameters,
        **optional,
    )


def parameter_values(model_description: ModelDescription, binding: Binding) -> dict[str, float]:
    """The Table 1 parameters (PARAMETERS) the binding maps and the mapping gives no value, at the
    FMU's start values, in standard units: the vehicle as the FMU describes it. A mapped parameter
    without a start value is left out."""
    stated = dict(binding.stated)
    starts = {v.valueReference: v.start for v in model_description.modelVariables if v.type in REAL_TYPES}
    values: dict[str, float] = {}
    for name, b in zip(PARAMETERS, binding.parameters):
        start = None if b is None else starts.get(b.vr)
        if b is not None and start is not None and name not in stated:
            values[name] = b.scale * float(start) + b.offset
    return values
