"""Scenario specifications: what to fly, from where, for how long, with which faults.

One typed spec (pydantic, so the REST API validates it with the same model) flows from the API
or the command line to the run engines, which turn it into the controller's frozen config.
Units are SI throughout: positions [m], velocities [m/s], angles [rad], forces [N], times [s].
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import replace
from functools import cached_property
from typing import Annotated, Any, Literal, Self

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from quadftc.control.config import ControllerConfig, ControllerKind, Profile
from quadftc.params import FLIGHT_S, TABLE1, QuadrotorParams

Vec3 = Annotated[list[float], Field(min_length=3, max_length=3)]
# A point in space [m], each coordinate within 1,000 km: the path's legs, errors and costs are
# squares of differences of points, and a coordinate near the float limit made them overflow to
# infinity (a waypoints path at 1e300 m got an infinite duration instead of a refusal).
POSITION_LIMIT_M = 1e6
Position = Annotated[
    list[Annotated[float, Field(ge=-POSITION_LIMIT_M, le=POSITION_LIMIT_M)]], Field(min_length=3, max_length=3)
]


# The one configuration of every model a client sends (specs, faults, the API's request bodies): no
# unknown field, and no float that is NaN or infinite anywhere in it (a NaN compares false with every
# bound, an infinity passes a lower bound; either would be stored, and JSON has neither to give back).
INPUT_CONFIG = ConfigDict(extra="forbid", allow_inf_nan=False)


class _Model(BaseModel):
    model_config = ConfigDict(**INPUT_CONFIG, frozen=True)


class ReferenceSpec(_Model):
    """The desired path. `paper-spiral` is the CHOICE of docs/paper-notes.md (Section 6 gives none)."""

    kind: Literal["paper-spiral", "hover", "step", "circle", "figure-eight", "waypoints"] = "paper-spiral"
    center: Position = Field(default_factory=lambda: [0.0, 0.0, 1.0], description="hover point / circle centre [m]")
    # Bounded so that the path's acceleration (radius (2 pi / period)^2) stays a finite number the
    # controller can work with: a far smaller period overflows, a far larger radius ends in NaN commands.
    radius: float = Field(default=1.0, gt=0, le=10_000.0, description="circle / figure-eight size [m]")
    period: float = Field(default=10.0, ge=0.1, description="circle / figure-eight period [s]")
    step: Position = Field(default_factory=lambda: [1.0, 0.0, 0.0], description="step size [m]")
    step_time: float = Field(default=1.0, ge=0, description="time of the step [s]")
    waypoints: list[Position] = Field(default_factory=list, description="waypoints [m], flown at constant speed")
    # at least 1 mm/s: a leg of up to 2,000 km over a smaller speed is no longer a finite time
    speed: float = Field(default=1.0, ge=1e-3, description="waypoint speed [m/s]")

    @model_validator(mode="after")
    def _waypoints_needed(self) -> Self:
        if self.kind == "waypoints" and len(self.waypoints) < 2:
            raise ValueError("a waypoints reference needs at least two waypoints")
        return self


class InitialSpec(_Model):
    p: Position = Field(default_factory=lambda: [11.0, 0.0, 20.0])
    v: Vec3 = Field(default_factory=lambda: [0.0, 2.0, 0.0])
    q: Vec3 = Field(default_factory=lambda: [0.0, 0.0, 0.0])
    omega: Vec3 = Field(default_factory=lambda: [0.0, 0.0, 0.0])


class LostWhen(_Model):
    """When a vehicle counts as lost and its run ends early (a state that is no longer finite is
    always lost). The error bound holds once the vehicle has been inside it, so a start farther
    than the bound (a convergence study) is not a loss while it closes in."""

    err_above_m: float = Field(default=5.0, gt=0, description="position error past which the vehicle is lost [m]")
    z_below_m: float | None = Field(
        default=None,
        description="height under which the vehicle is lost [m]; null: 0.5 m under the reference's whole path",
    )


class _FaultBase(_Model):
    at_s: float | None = Field(default=None, ge=0, description="sim time the fault takes effect [s]; null = now")


class RotorLoE(_FaultBase):
    """Loss of effectiveness of one rotor: its thrust becomes effectiveness * command."""

    kind: Literal["rotor_loe"] = "rotor_loe"
    rotor: int = Field(ge=1, le=4)
    # Above 0: four rotors at 0 leave no thrust, and the true sigma_p (m / sigma_T) has no value.
    effectiveness: float = Field(gt=0.0, le=1.0, description="fraction of the commanded thrust delivered, (0, 1]")


class RotorBias(_FaultBase):
    """Additive thrust bias on one rotor [N] (e.g. the paper's over-voltage +1 N)."""

    kind: Literal["rotor_bias"] = "rotor_bias"
    rotor: int = Field(ge=1, le=4)
    bias_n: float = Field(ge=-20.0, le=20.0)


class WrenchFault(_FaultBase):
    """Wrench-level fault of eq. (5): T = sigma_T u_T + sigma_T0, tau = sigma_tau u_tau + sigma_tau0."""

    kind: Literal["wrench"] = "wrench"
    # Above 0, like a rotor's effectiveness: the true sigma_p is m / sigma_T.
    sigma_T: float = Field(default=1.0, gt=0.0, le=1.0, description="thrust effectiveness, (0, 1]")
    sigma_tau: Vec3 = Field(default_factory=lambda: [1.0, 1.0, 1.0])
    sigma_T0: float = Field(default=0.0, ge=-20.0, le=20.0)
    sigma_tau0: Vec3 = Field(default_factory=lambda: [0.0, 0.0, 0.0])

    @field_validator("sigma_tau")
    @classmethod
    def _unit_interval(cls, v: list[float]) -> list[float]:
        if any(not 0.0 <= x <= 1.0 for x in v):
            raise ValueError("each sigma_tau must lie in [0, 1]")
        return v


class Gust(_FaultBase):
    """A wind gust: an inertial force pulse `peak_n * (1 - cos(2 pi s)) / 2`, s in [0, 1] over duration."""

    kind: Literal["gust"] = "gust"
    peak_n: Vec3 = Field(default_factory=lambda: [2.0, 0.0, 0.0])
    duration_s: float = Field(default=5.0, gt=0.0, le=600.0)
    profile: Literal["one-minus-cos", "step"] = "one-minus-cos"


class MassRate(_FaultBase):
    """Mass changing during flight [kg/s] (negative: fuel burn / payload drop), inertia scaled."""

    kind: Literal["mass_rate"] = "mass_rate"
    rate_kg_s: float = Field(ge=-1.0, le=1.0)


class ClearFaults(_FaultBase):
    """Back to healthy actuators, no wind, constant mass."""

    kind: Literal["clear"] = "clear"


FaultSpec = Annotated[RotorLoE | RotorBias | WrenchFault | Gust | MassRate | ClearFaults, Field(discriminator="kind")]


# table1: the paper's value; fmu: the FMU's mapped parameter (or the mapping's value set into it);
# upload: stated in the upload; node: stated by the remote plant node (quadftc plant --t-max)
VehicleSource = Literal["table1", "fmu", "upload", "node"]
VEHICLE_PARAMETERS = tuple(p.name for p in TABLE1)  # m, l, g, Ixx, Iyy, Izz: the controller's nominal model
ROTORS = 4


class VehicleSpec(_Model):
    """The vehicle the controller models: its nominal Table 1 parameters as the plant gives them
    (read from the FMU's parameters named in the mapping, or stated in the upload; Table 1 for the
    rest), where each came from, and the most thrust one rotor gives when the upload states it."""

    m: float = Field(default=QuadrotorParams.m, gt=0, le=1e4, description="mass [kg]")
    l: float = Field(default=QuadrotorParams.l, gt=0, le=100.0, description="arm length [m]")
    g: float = Field(default=QuadrotorParams.g, gt=0, le=100.0, description="gravitational acceleration [m/s2]")
    Ixx: float = Field(default=QuadrotorParams.Ixx, gt=0, le=1e4, description="inertia about e_x [kg m2]")
    Iyy: float = Field(default=QuadrotorParams.Iyy, gt=0, le=1e4, description="inertia about e_y [kg m2]")
    Izz: float = Field(default=QuadrotorParams.Izz, gt=0, le=1e4, description="inertia about e_z [kg m2]")
    T_max: float | None = Field(default=None, gt=0, description="most thrust one rotor gives [N]; null: not known")
    source: dict[str, VehicleSource] = Field(
        default_factory=dict, description="where each parameter came from; one left out is Table 1's"
    )

    @field_validator("source")
    @classmethod
    def _known_names(cls, v: dict[str, VehicleSource]) -> dict[str, VehicleSource]:
        unknown = sorted(set(v) - {*VEHICLE_PARAMETERS, "T_max"})
        if unknown:
            raise ValueError(f"source names unknown parameters {', '.join(unknown)}")
        return v

    @classmethod
    def of(cls, from_fmu: dict[str, float], given: dict[str, float], given_by: VehicleSource = "upload") -> VehicleSpec:
        """The vehicle from the FMU's parameter values (source "fmu") and the values given besides
        (`given_by`; they win), Table 1 for the rest. A ValueError if a value is out of range."""
        source: dict[str, VehicleSource] = {**{k: "fmu" for k in from_fmu}, **{k: given_by for k in given}}
        return cls.model_validate({**from_fmu, **given, "source": source})

    @property
    def params(self) -> QuadrotorParams:
        return QuadrotorParams(**{name: getattr(self, name) for name in VEHICLE_PARAMETERS})

    def record(self) -> dict[str, Any]:
        """The values and the source of each, as a run records them."""
        names = (*VEHICLE_PARAMETERS, "T_max")
        values: dict[str, Any] = {name: getattr(self, name) for name in names}
        values["source"] = {name: self.source.get(name, "table1") for name in names if values[name] is not None}
        return values

    def hover_refusal(self) -> str | None:
        """Why the rotors cannot hold this vehicle in a hover (None: they can, or T_max is unknown)."""
        if self.T_max is None:
            return None
        need, most = self.m * self.g, ROTORS * self.T_max
        if need <= most:
            return None
        return (
            f"the vehicle cannot hover: m g = {self.m:g} × {self.g:g} = {need:.4g} N needs more than the "
            f"{ROTORS} × T_max = {ROTORS} × {self.T_max:g} = {most:.4g} N the thrust set allows"
        )


_GAIN_FIELDS = ("lambda_p", "lambda_q", "c_p", "c_q", "kappa_p", "kappa_p0", "kappa_q", "kappa_q0", "eps")
_MPC_FIELDS = ("Np", "RT")
_Pos = Annotated[float, Field(gt=0)]
_NonNeg = Annotated[float, Field(ge=0)]
_PosVec3 = Annotated[list[_Pos], Field(min_length=3, max_length=3)]


class GainOverrides(_Model):
    """Gains, horizons and the discretisation of the adaptive laws, laid over the profile's; a
    field left out (null) keeps the profile's value. The laws and constraints stay the paper's."""

    lambda_p: _Pos | None = Field(default=None, description="(10) lambda_p [1/s]")
    lambda_q: _Pos | None = Field(default=None, description="(28) lambda_q")
    c_p: _Pos | None = Field(default=None, description="(12), (18e) c_p [1/s]")
    c_q: _Pos | None = Field(default=None, description="(29) c_q")
    kappa_p: _NonNeg | None = Field(default=None, description="(17a) kappa_p")
    kappa_p0: _NonNeg | None = Field(default=None, description="(17b) kappa_p0")
    kappa_q: _NonNeg | None = Field(default=None, description="(27a-c) kappa_q")
    kappa_q0: _NonNeg | None = Field(default=None, description="(27d) kappa_q0")
    eps: float | None = Field(default=None, gt=0, le=1, description="(8) singular-perturbation epsilon")
    Np: int | None = Field(default=None, ge=1, le=20, description="MPC prediction horizon [outer intervals]")
    N: int | None = Field(default=None, ge=1, le=20, description="inner steps per outer step")
    Q: _PosVec3 | None = Field(default=None, description="(18a) diagonal of Q")
    Rq: _PosVec3 | None = Field(default=None, description="(18a) diagonal of R_q")
    RT: _Pos | None = Field(default=None, description="(18a) R_T")
    inner_adapt_literal: bool | None = Field(
        default=None, description="(27) read with eps^2 (true, the default reading) or eps^1 on s_q"
    )

    def applied_to(self, cfg: ControllerConfig) -> ControllerConfig:
        """`cfg` with the given fields replaced (ValueError if the result is not a valid config)."""
        gains = {k: getattr(self, k) for k in _GAIN_FIELDS if getattr(self, k) is not None}
        mpc: dict[str, Any] = {k: getattr(self, k) for k in _MPC_FIELDS if getattr(self, k) is not None}
        for name in ("Q", "Rq"):
            value = getattr(self, name)
            if value is not None:
                mpc[name] = tuple(float(x) for x in value)
        cfg = cfg.with_(gains=replace(cfg.gains, **gains), mpc=replace(cfg.mpc, **mpc))
        if self.N is not None:
            cfg = cfg.with_(N=self.N)
        if self.inner_adapt_literal is not None:
            cfg = cfg.with_(inner_adapt_literal=self.inner_adapt_literal)
        return cfg


class ControllerOverrides(_Model):
    kind: ControllerKind = Field(
        default="lmpc",
        description="lmpc: the paper's adaptive MPC; pid: the cascaded PID baseline (no fault knowledge)",
    )
    profile: Profile = Field(
        default="paper",
        description="paper: the Section 6 gains; tuned: the same laws and constraints with other gains",
    )
    adapt: bool = True
    solver: Literal["fast", "ipopt"] = "fast"
    T_bar: float | None = Field(default=None, gt=0, description="thrust bound T-bar of (3a) [N]; paper: 2")
    anti_windup: bool | None = Field(
        default=None,
        description="hold the estimates while the inputs saturate (not in the paper; helps far starts); "
        "null: the profile's (off for paper, on for tuned)",
    )
    codegen: bool | None = Field(
        default=None,
        description="compile the MPC's SQP to C (null: yes); false runs the same SQP interpreted by "
        "CasADi: slower flights, but no compile (minutes) for a new horizon or weight",
    )
    gains: GainOverrides | None = Field(
        default=None, description="gains, horizons and discretisation over the profile's (the laws stay the paper's)"
    )

    def applied_to(self, cfg: ControllerConfig) -> ControllerConfig:
        """`cfg` with these settings laid over it (anti_windup, T_bar and gains only when given)."""
        cfg = cfg.with_(kind=self.kind, adapt=self.adapt).with_solver(self.solver)
        if self.anti_windup is not None:
            cfg = cfg.with_(anti_windup=self.anti_windup)
        if self.gains is not None:
            cfg = self.gains.applied_to(cfg)
        if self.codegen is not None:
            cfg = cfg.with_(mpc=replace(cfg.mpc, codegen=self.codegen))
        if self.T_bar is not None:
            cfg = cfg.with_(bounds=replace(cfg.bounds, T_bar=self.T_bar))
        return cfg


def _plain(value: object, only_set: bool = False) -> object:
    """Models as plain data (with only_set: only the fields that were set); other values as given."""
    if isinstance(value, BaseModel):
        return value.model_dump(exclude_unset=only_set)
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def _refuse_unknown(what: str, given: object, known: Iterable[str]) -> None:
    if not isinstance(given, dict):
        raise ValueError(f"{what} overrides must be a mapping of field names to values, got {type(given).__name__}")
    unknown = sorted(set(given) - set(known))
    if unknown:
        raise ValueError(f"unknown {what} field(s) {', '.join(unknown)}; known: {', '.join(known)}")


class ScenarioSpec(_Model):
    name: str = "custom"
    description: str = ""
    duration_s: float = Field(default=FLIGHT_S, gt=0.0, le=3600.0)
    reference: ReferenceSpec = Field(default_factory=ReferenceSpec)
    initial: InitialSpec | None = Field(
        default=None,
        description="the start; null: on the reference at t = 0 (p_d(0), its velocity, level, no rotation)",
    )
    faults: list[FaultSpec] = Field(default_factory=list)
    controller: ControllerOverrides = Field(default_factory=ControllerOverrides)
    lost_when: LostWhen = Field(default_factory=LostWhen)
    vehicle: VehicleSpec | None = Field(
        default=None,
        description="the vehicle the controller models; null: Table 1 (the service sets it from the plant)",
    )

    @model_validator(mode="after")
    def _faults_inside_run(self) -> Self:
        for f in self.faults:
            if f.at_s is not None and f.at_s > self.duration_s:
                raise ValueError(f"fault {f.kind} at {f.at_s} s lies after the run's end ({self.duration_s} s)")
        return self

    def with_overrides(self, **overrides: object) -> ScenarioSpec:
        """This spec with the given fields laid over it, re-validated (a shorter duration may cut a
        fault). A field given as None stays as it is; any other replaces the field whole, except
        `controller`: its settings are independent knobs, so only the ones given change (of a
        ControllerOverrides model, the ones that were set on it). Values are models or plain data.
        An unknown field, at the top or in `controller`, is a ValueError."""
        _refuse_unknown("scenario", overrides, type(self).model_fields)
        data = self.model_dump()
        for name, value in overrides.items():
            if value is None:
                continue
            if name == "controller":
                given = _plain(value, only_set=True)
                _refuse_unknown("controller", given, ControllerOverrides.model_fields)
                data["controller"].update(given)
            else:
                data[name] = _plain(value)
        return ScenarioSpec.model_validate(data)

    @cached_property
    def controller_config(self) -> ControllerConfig:
        """The controller's configuration for this spec: its profile's (Section 6 or tuned) with
        the spec's other controller settings. Built once per spec, so the service's check that a run can be flown
        and the run itself use one configuration. A ValueError if the settings leave no input set."""
        cfg = self.controller.applied_to(ControllerConfig.profile(self.controller.profile))
        if self.vehicle is None or self.vehicle.params == cfg.params:
            return cfg
        cfg = cfg.with_(params=self.vehicle.params)
        if self.controller.codegen is None:
            # The compiled solver holds Table 1 as constants: another vehicle would compile a
            # solver of its own (minutes), so it flies the same SQP interpreted unless asked.
            cfg = cfg.with_(mpc=replace(cfg.mpc, codegen=False))
        return cfg

    @property
    def first_fault_s(self) -> float | None:
        times = [f.at_s for f in self.faults if f.at_s is not None and f.kind != "clear"]
        return min(times) if times else None
