"""The messages quadftc's participants exchange over Zenoh, as frozen dataclasses.

The plant state is `quadftc.plant.interface.PlantState` itself, and the outer sample with its
solve statistics is the controller's own `quadftc.control.outer.OuterSample` (stats
`quadftc.control.mpc.MPCStats`): the codec encodes and decodes those types directly. The wire
layouts: docs/wire.md.

Those two are re-exported lazily (on first access): importing quadftc.control loads CasADi, which
costs a plant process nearly half a second of CPU at every start, and a plant never handles an
outer sample.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from enum import Enum
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

import numpy as np

from quadftc.plant.interface import Faults, InitialState
from quadftc.sim.scenario import VehicleSpec
from quadftc.types import readonly_vector

if TYPE_CHECKING:  # re-exported: the outer sample is one of the messages, defined once by the controller
    from quadftc.control.mpc import MPCStats as MPCStats
    from quadftc.control.outer import OuterSample as OuterSample


def __getattr__(name: str) -> Any:
    """The controller's message types, imported when first asked for (see the module's docstring)."""
    if name == "OuterSample":
        from quadftc.control.outer import OuterSample

        return OuterSample
    if name == "MPCStats":
        from quadftc.control.mpc import MPCStats

        return MPCStats
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _frozen_map(value: Mapping[str, Any] | None) -> Mapping[str, Any]:
    return MappingProxyType(dict(value or {}))


@dataclass(frozen=True)
class RotorCommand:
    """The inner loop's output for step k: rotor thrusts T1..T4 [N] to hold over [k dt, (k+1) dt)."""

    k: int
    t: float  # k dt [s]
    rotors: np.ndarray  # (4,) [N]

    def __post_init__(self) -> None:
        object.__setattr__(self, "rotors", readonly_vector(self.rotors, 4, "rotors"))


@dataclass(frozen=True)
class Estimates:
    """The adaptive estimates in use at step k."""

    k: int
    t: float
    sigma_p: float
    sigma_p0: np.ndarray  # (3,)
    sigma_q: np.ndarray  # (3,)
    sigma_q0: np.ndarray  # (3,)

    def __post_init__(self) -> None:
        for name in ("sigma_p0", "sigma_q", "sigma_q0"):
            object.__setattr__(self, name, readonly_vector(getattr(self, name), 3, name))


@dataclass(frozen=True)
class FaultCommand:
    """Set the plant's fault inputs to `faults` (absolute, not a delta) before it integrates from
    step at_k to at_k + 1, so the state at at_k + 1 is the first to feel them."""

    at_k: int
    faults: Faults


class Phase(str, Enum):
    idle = "idle"
    starting = "starting"
    running = "running"
    done = "done"
    failed = "failed"


@dataclass(frozen=True)
class Event:
    """Something that happened at step k (watchdog tripped, fault applied, plant lost, ...)."""

    k: int
    t: float
    source: str  # "plant", "controller", ...
    kind: str
    detail: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "detail", _frozen_map(self.detail))


@dataclass(frozen=True)
class Status:
    """A participant's periodic report: phase, timing statistics and reject counters."""

    k: int
    t: float
    source: str
    phase: Phase
    stats: Mapping[str, Any] = field(default_factory=dict)
    rejects: Mapping[str, int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "phase", Phase(self.phase))
        object.__setattr__(self, "stats", _frozen_map(self.stats))
        object.__setattr__(self, "rejects", _frozen_map(self.rejects))


class SafetyPolicy(str, Enum):
    """What the plant does when its watchdog trips (no command for watchdog_s)."""

    hold = "hold"  # keep applying the last command
    hover = "hover"  # apply m g / 4 on every rotor
    stop = "stop"  # end the run as failed


@dataclass(frozen=True)
class RunRequest:
    """Start a run on a remote plant node (sent as JSON to keys.plant_start(name)).

    n_steps inner steps of dt are flown (the last state has k = n_steps). speed None flies as fast
    as the lock-step allows; speed s > 0 paces the plant to s x real time. realtime=True (needs a
    speed) makes the plant keep its clock: a command that is not there at its deadline is replaced
    by the last one received (sample-and-hold) and counted late. Without realtime the plant always
    waits for the command of step k, so the flight does not depend on the pacing.
    """

    run_id: str
    dt: float
    n_steps: int
    initial: InitialState = field(default_factory=InitialState)
    speed: float | None = None
    realtime: bool = False
    watchdog_s: float = 1.0
    safety: SafetyPolicy = SafetyPolicy.hover
    faults: tuple[FaultCommand, ...] = ()
    status_every: int = 50  # steps between status samples
    start_timeout_s: float = 5.0  # how long the plant waits for a subscriber of its state

    def __post_init__(self) -> None:
        from quadftc.bus.keys import check_run_id

        check_run_id(self.run_id)
        if not (isinstance(self.dt, (int, float)) and math.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"dt must be a positive finite number of seconds, got {self.dt!r}")
        if isinstance(self.n_steps, bool) or not isinstance(self.n_steps, (int, np.integer)) or self.n_steps < 1:
            raise ValueError(f"n_steps must be a positive integer, got {self.n_steps!r}")
        if self.speed is not None and not (math.isfinite(self.speed) and self.speed > 0):
            raise ValueError(f"speed must be None (as fast as possible) or > 0, got {self.speed!r}")
        if self.realtime and self.speed is None:
            raise ValueError("realtime=True needs a speed (the plant's clock runs at speed x real time)")
        if not (math.isfinite(self.watchdog_s) and self.watchdog_s > 0):
            raise ValueError(f"watchdog_s must be > 0, got {self.watchdog_s!r}")
        if not (isinstance(self.status_every, int) and self.status_every >= 1):
            raise ValueError(f"status_every must be a positive integer, got {self.status_every!r}")
        if not (math.isfinite(self.start_timeout_s) and self.start_timeout_s > 0):
            raise ValueError(f"start_timeout_s must be > 0, got {self.start_timeout_s!r}")
        object.__setattr__(self, "n_steps", int(self.n_steps))
        object.__setattr__(self, "dt", float(self.dt))
        object.__setattr__(self, "safety", SafetyPolicy(self.safety))
        object.__setattr__(self, "faults", tuple(sorted(self.faults, key=lambda f: f.at_k)))

    def step_wall_s(self) -> float | None:
        """Wall-clock seconds per step when paced, else None."""
        return None if self.speed is None else self.dt / self.speed


@dataclass(frozen=True)
class RunReply:
    """The plant's answer to a RunRequest."""

    run_id: str
    accepted: bool
    plant: str
    reason: str = ""  # why not accepted: "busy", "bad_request: ...", "plant_error: ..."


@dataclass(frozen=True)
class PlantInfo:
    """What a plant node tells the service about its plant (the reply on keys.plant_info(name)),
    as an upload's check tells it about an uploaded FMU: the vehicle the controller models, and
    what the plant cannot be given, so that a run it cannot fly is refused at the request."""

    plant: str
    vehicle: VehicleSpec = field(default_factory=VehicleSpec)
    # the disturbances it has no inputs for (quadftc.plant.mapping.Binding.missing_disturbance_inputs)
    missing_inputs: tuple[str, ...] = ()
    # the initial-state signals it has no parameters for (Binding.missing_initial_state)
    missing_initial: tuple[str, ...] = ()
