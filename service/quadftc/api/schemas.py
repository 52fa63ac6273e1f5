"""The API's request and response bodies. Scenario and fault bodies are the simulation's own
models (quadftc.sim.scenario): one definition validates the command line, the driver and the API.

Create schemas take what a client may send; Public schemas are what the service answers.
"""

from __future__ import annotations

import logging
import math
from typing import Any, Literal, Self

import numpy as np
from pydantic import BaseModel, Field, PrivateAttr, ValidationError, model_validator

from quadftc.engine.run_process import AHEAD_STEPS
from quadftc.sim.core import RunStatus
from quadftc.sim.presets import PRESETS
from quadftc.sim.scenario import (
    INPUT_CONFIG,
    ControllerOverrides,
    FaultSpec,
    InitialSpec,
    LostWhen,
    ReferenceSpec,
    ScenarioSpec,
)
from quadftc.sim.telemetry import COLUMNS

# The pacing of a real-time run's last this many seconds, beside that of its whole flight: a stall
# at its start (other runs starting, a slow first solve) stays in the whole flight's figures for good.
PACING_RECENT_S = 10.0

log = logging.getLogger(__name__)

RunMode = Literal["lockstep", "realtime"]
BUILTIN_PLANT = "builtin"
# Overrides a create request may lay over its scenario (ScenarioSpec.with_overrides: a field whole,
# the controller setting by setting).
SPEC_OVERRIDES = ("duration_s", "reference", "initial", "faults", "controller", "lost_when")


class _Body(BaseModel):
    model_config = INPUT_CONFIG


class RunCreate(_Body):
    """A run: a preset (`scenario`) or a full spec (`spec`), with optional overrides."""

    scenario: str | None = Field(None, description="a preset name from GET /api/scenarios", examples=["paper-fault"])
    spec: ScenarioSpec | None = Field(None, description="a full scenario spec (instead of `scenario`)")
    mode: RunMode = Field(
        "lockstep", description="lockstep: as fast as possible; realtime: paced to wall clock x speed"
    )
    # At least 1/100: the pacing waits dt / speed per step, and a vanishing speed overflows that wait.
    speed: float = Field(1.0, ge=0.01, le=1000.0, description="real-time factor (realtime mode only), 0.01..1000")
    plant: str = Field(BUILTIN_PLANT, description="`builtin` or the id of an uploaded plant (GET /api/plants)")
    duration_s: float | None = Field(None, description="override the scenario's duration [s]")
    reference: ReferenceSpec | None = Field(None, description="override the scenario's reference")
    initial: InitialSpec | None = Field(None, description="override the scenario's initial state")
    faults: list[FaultSpec] | None = Field(None, description="override the scenario's scheduled faults")
    controller: ControllerOverrides | None = Field(None, description="override the controller (e.g. adapt: false)")
    lost_when: LostWhen | None = Field(None, description="override when the vehicle counts as lost (the run ends)")

    _resolved: ScenarioSpec | None = PrivateAttr(default=None)

    @model_validator(mode="after")
    def _resolves(self) -> Self:
        # an unknown preset or an override that breaks the spec is a 422 here; the spec built for
        # the check is the one the run flies
        self._resolved = self._build_spec()
        return self

    def scenario_spec(self) -> ScenarioSpec:
        """The spec this request flies: the preset or spec, with the overrides laid over it."""
        return self._resolved if self._resolved is not None else self._build_spec()

    def _build_spec(self) -> ScenarioSpec:
        if (self.scenario is None) == (self.spec is None):
            raise ValueError("give exactly one of `scenario` (a preset name) and `spec` (a full scenario)")
        if self.spec is not None:
            base = self.spec
        elif self.scenario not in PRESETS:
            raise ValueError(f"unknown scenario {self.scenario!r}; presets: {', '.join(PRESETS)}")
        else:
            base = PRESETS[self.scenario]
        overrides = {name: getattr(self, name) for name in SPEC_OVERRIDES if getattr(self, name) is not None}
        if not overrides:
            return base
        return base.with_overrides(**overrides)


class RunPublic(BaseModel):
    id: str
    name: str = Field(description="the scenario's name")
    status: RunStatus
    mode: RunMode
    speed: float
    plant: str
    created_at: float = Field(description="wall clock, Unix seconds")
    started_at: float | None = None
    ended_at: float | None = None
    k: int = Field(description="the next inner step to fly (= samples recorded)")
    sim_time_s: float = Field(description="simulated time reached [s]")
    duration_s: float
    n_steps: int | None = None
    progress: float = Field(description="fraction of the run flown, 0..1")
    metrics: dict[str, Any] | None = Field(
        None, description="live while flying, final once ended (quadftc.sim.metrics keys)"
    )
    error: str | None = None
    pacing: dict[str, Any] | None = Field(
        None,
        description="real-time runs: steps, missed deadlines, lateness median/p99/max [ms] against the "
        "wall clock (a step misses its deadline when its row comes after the next step was due); `recent`: "
        f"the same over the last {PACING_RECENT_S:g} s",
    )
    spec: ScenarioSpec | None = Field(description="the spec flown; null when its stored record no longer validates")

    @classmethod
    def from_record(cls, r: dict) -> RunPublic:
        """From a run record of the store (or of a live run, same shape). A stored record this version
        no longer reads (a spec written before a bound was added) is answered as it is stored, with the
        reason in `error`: one such run never makes the list of every other run fail."""
        try:
            return cls._from_valid(r)
        except (ValidationError, KeyError, TypeError, ValueError) as exc:
            return cls._unreadable(r, exc)

    @classmethod
    def _from_valid(cls, r: dict) -> RunPublic:
        spec = ScenarioSpec.model_validate(r["spec"])
        k, n = r["k"], r["n_steps"]
        return cls(
            id=r["id"],
            name=r["name"],
            status=r["status"],
            mode=r["mode"],
            speed=r["speed"],
            plant=r["plant_id"],
            created_at=r["created_at"],
            started_at=r["started_at"],
            ended_at=r["ended_at"],
            k=k,
            sim_time_s=k * (r["dt"] or 0.0),
            duration_s=spec.duration_s,
            n_steps=n,
            progress=min(1.0, k / n) if n else 0.0,
            metrics=r["metrics"],
            error=r["error"],
            spec=spec,
            pacing=r.get("pacing"),
        )

    @classmethod
    def _unreadable(cls, r: dict, exc: Exception) -> RunPublic:
        log.warning("run %s: its stored record no longer validates: %s", r.get("id"), _reason(exc))
        status = r.get("status") if r.get("status") in tuple(RunStatus) else RunStatus.failed
        mode = r.get("mode") if r.get("mode") in ("lockstep", "realtime") else "lockstep"
        times = {name: _finite_or(r.get(name), None) for name in ("started_at", "ended_at")}
        return cls(
            id=str(r.get("id")),
            name=str(r.get("name")),
            plant=str(r.get("plant_id")),
            k=r["k"] if isinstance(r.get("k"), int) else 0,
            sim_time_s=0.0,
            duration_s=0.0,
            progress=0.0,
            error=f"the stored record no longer validates ({_reason(exc)})"
            + (f"; the run's own error: {r['error']}" if r.get("error") else ""),
            spec=None,
            status=status,
            mode=mode,
            speed=_finite_or(r.get("speed"), 1.0),
            created_at=_finite_or(r.get("created_at"), 0.0),
            **times,
        )


def _finite_or(value: object, default: float | None) -> float | None:
    return float(value) if isinstance(value, (int, float)) and math.isfinite(value) else default


def _reason(exc: Exception) -> str:
    """What is wrong, in the user's terms: field paths and pydantic's messages, not the values."""
    if isinstance(exc, ValidationError):
        return "; ".join(f"{'.'.join(map(str, e['loc'])) or 'spec'}: {e['msg']}" for e in exc.errors()[:5])
    return f"{type(exc).__name__}: {exc}"


class EventPublic(BaseModel):
    id: int = Field(description="position in the run's event list")
    kind: str = Field(
        description="a fault kind, or what happened: run_failed, run_lost, saturation_start, saturation_end, "
        "foreign_fault (the plant applied a fault this run did not command)"
    )
    k: int = Field(description="inner step at which it takes effect")
    t: float = Field(description="sim time at which it takes effect [s] (k * dt)")
    requested_t: float | None = Field(
        None,
        description="the at_s a fault was asked for, when it takes effect later (t): a real-time run "
        f"computes up to {AHEAD_STEPS} steps before they are due and shown, and a fault cannot change "
        "the steps computed; null otherwise",
    )
    params: dict[str, Any]
    description: str = Field(description="what it does, in words, e.g. 'rotor 1 bias +1.00 N'")
    source: Literal["scenario", "api", "engine", "service", "bus"] = Field(
        description="who applied it: the scenario, an API request, the engine, the service, or the bus "
        "(someone outside the run)"
    )
    created_at: float


def row_json(row: np.ndarray) -> dict[str, float | None]:
    """One telemetry row as JSON: column name -> value, null where NaN (JSON has no NaN)."""
    return {name: (x if math.isfinite(x) else None) for name, x in zip(COLUMNS, row.tolist())}


class TelemetryPage(BaseModel):
    run_id: str
    columns: list[str]
    start: int
    count: int
    total: int = Field(description="samples recorded so far")
    next: int | None = Field(description="`start` of the next page, null when none (yet)")
    rows: list[dict[str, float | None]]


class MpcSolve(BaseModel):
    k: int
    t: float
    success: bool
    iterations: float | None
    solve_ms: float | None
    fallback: bool
    relaxed: bool
    cost: float | None


class MpcStats(BaseModel):
    run_id: str
    solves: list[MpcSolve]
    summary: dict[str, Any] = Field(description="the mpc_* keys of the run's metrics")


class ScenarioPublic(BaseModel):
    name: str
    description: str
    spec: ScenarioSpec


class VehicleStated(_Body):
    """The vehicle's parameters an upload states (each optional), in SI units: a Table 1 value is
    set into the FMU where the mapping names its parameter, else the controller takes it as stated;
    T_max, the most thrust one rotor gives, is checked against a hover at each run request."""

    m: float | None = Field(None, gt=0, le=1e4, description="mass [kg]")
    l: float | None = Field(None, gt=0, le=100.0, description="arm length [m]")
    g: float | None = Field(None, gt=0, le=100.0, description="gravitational acceleration [m/s2]")
    Ixx: float | None = Field(None, gt=0, le=1e4, description="inertia about e_x [kg m2]")
    Iyy: float | None = Field(None, gt=0, le=1e4, description="inertia about e_y [kg m2]")
    Izz: float | None = Field(None, gt=0, le=1e4, description="inertia about e_z [kg m2]")
    T_max: float | None = Field(None, gt=0, le=1e4, description="most thrust one rotor gives [N]")


class PlantMeta(_Body):
    """What an FMU upload says besides the file: its name, the variable mapping it needs and what it
    states of the vehicle."""

    name: str = Field(min_length=1, max_length=100, pattern=r"^[A-Za-z0-9][A-Za-z0-9 ._-]*$")
    mapping: dict[str, Any] | None = Field(
        None, description='{"signals": {standard signal: FMU variable}} (quadftc.plant.mapping); null: standard names'
    )
    vehicle: VehicleStated | None = Field(
        None,
        description="the vehicle's nominal parameters (set into the FMU where the mapping names them, else "
        "taken as stated) and the rotors' thrust limit; null: the FMU's mapped parameters, Table 1 for the rest",
    )

    def stated(self) -> dict[str, float]:
        """The vehicle values the upload states (none left out as null)."""
        return {} if self.vehicle is None else self.vehicle.model_dump(exclude_none=True)


class PlantCreate(PlantMeta):
    """An FMI 2.0 co-simulation FMU, base64-encoded, with the variable mapping it needs."""

    fmu_base64: str = Field(min_length=1, description="the .fmu file (a zip archive), base64")


class PlantPublic(BaseModel):
    id: str
    name: str
    kind: Literal["builtin", "uploaded", "remote"]
    mapping: dict[str, Any] | None = None
    info: dict[str, Any] = Field(default_factory=dict)
    created_at: float | None = None


class Problem(BaseModel):
    """An error answer: a message, or (422 on a malformed request) the validation errors."""

    detail: str | list[dict[str, Any]]


def problems(*codes: int) -> dict[int | str, dict[str, Any]]:
    """OpenAPI `responses` entries for the error statuses an endpoint can answer."""
    what = {
        400: "the request body could not be read (e.g. not UTF-8)",
        401: "a bearer token is required (a token is configured)",
        403: "uploads are disabled while no token is configured",
        404: "an unknown run, plant or scenario in the path",
        409: "the request does not fit the resource's state",
        413: "the request body is too large",
        415: "the request body is of a media type the endpoint does not take",
        422: "a malformed request, or one that cannot be applied",
        429: "too many live streams are open on the run (settings: max_stream_subscribers)",
        507: "a storage limit is reached and no ended run may be pruned (settings: max_stored_runs, max_stored_bytes)",
    }
    return {code: {"model": Problem, "description": what[code]} for code in codes}


# Step indices a query may name: far beyond any run (3600 s / 0.02 s = 180 000 steps), well inside
# SQLite's 64-bit INTEGER even when a start and a limit are added.
MAX_STEP = 2**31 - 1


class ServiceInfo(BaseModel):
    version: str
    data_dir: str | None = Field(description="the data directory; null unless the request carries the token")
    auth: bool = Field(description="whether state-changing endpoints need a bearer token")
    live_runs: int
    max_live_runs: int
    viewer_url: str | None
    docs_url: str
