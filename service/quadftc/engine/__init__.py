"""The seam between the service and whatever flies a run.

The run manager drives a `RunEngine` from one worker thread per run: `step()` until `done`, then
`metrics()` and `close()`. The only call from another thread is `add_fault`, and the manager
serialises it with `step()` under the run's lock, so an engine needs no locking of its own.

An `EngineFactory` builds one engine for a scenario and a plant; it is called in the run's worker
thread (building a controller or loading an FMU may take seconds). `ENGINES` names the two the
service offers: the process engine (the plant node in a process of its own, over Zenoh) and the
in-process engine (controller and FMU in that thread). The process engine flies real-time runs as
`REALTIME_ENGINES` says: by default loops and plant together in a process of their own. All fly
over quadftc.sim.core.RunCore.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from quadftc.engine.inprocess import InProcessRun
from quadftc.engine.run_process import ProcessRun
from quadftc.engine.zenoh import ZenohOptions, ZenohRun
from quadftc.sim.scenario import FaultSpec, ScenarioSpec
from quadftc.sim.telemetry import Telemetry


@runtime_checkable
class RunEngine(Protocol):
    dt: float  # inner step [s]
    n_steps: int  # steps of the whole run
    error: str | None  # why it failed, when it did
    events: list[dict]  # {kind, k, t, params}: scheduled faults first, then what add_fault/failures appended
    telemetry: Telemetry  # the rows flown so far (only appended: the service reads it while it flies)

    @property
    def status(self) -> Any: ...  # a RunStatus (or its value): created, running, finished, stopped, failed, lost

    @property
    def k(self) -> int: ...  # the next step to fly

    @property
    def done(self) -> bool: ...

    def step(self) -> np.ndarray | None:
        """Fly step k; the telemetry row of step k in COLUMNS order, or None once done."""

    def add_fault(self, spec: FaultSpec) -> dict:
        """Schedule a fault (at its at_s, or now); its event. ValueError for a fault in the past."""

    def metrics(self) -> dict:
        """Metrics over the steps flown so far (the keys of quadftc.sim.metrics)."""

    def stop(self) -> None: ...

    def close(self) -> None: ...


@runtime_checkable
class SelfPacing(Protocol):
    """An engine that can keep the wall clock itself (quadftc.engine.zenoh.ZenohRun): its loops
    sleep until each step is due, and its consumer takes the rows in batches instead of waking for
    every one. Optional: the run manager paces an engine without it step by step."""

    row_late_s: float | None  # how late the row step() returned last was made [s]; None: not timed (the first)

    def self_pace(self, step_wall_s: float) -> None:
        """Before the first step: fly one step per `step_wall_s` of wall time."""

    def ready(self) -> bool:
        """True when step() returns without waiting."""


@dataclass(frozen=True)
class PlantRef:
    """The plant a run flies: the built-in FMU (fmu_path None) or an uploaded one with its mapping
    file (quadftc.plant.mapping format; None: the FMU uses the standard signal names)."""

    id: str
    fmu_path: Path | None = None
    mapping: Path | None = None
    remote: str | None = None  # name of a remote plant node (fmu_path unused)
    session: Any = None  # the service's Zenoh session that sees the remote node
    name: str = "built-in Quadrotor"  # how the user knows it, for messages
    # the disturbances it has no inputs for (quadftc.plant.mapping.Binding.missing_disturbance_inputs);
    # empty also when not known (a remote node, an upload checked before this was recorded)
    missing_inputs: tuple[str, ...] = ()
    # the initial-state signals (quadftc.plant.mapping.INITIAL_STATE) it has no parameters for
    missing_initial: tuple[str, ...] = ()
    # the vehicle it gives the controller (quadftc.sim.scenario.VehicleSpec as a dict); None: Table 1
    vehicle: dict[str, Any] | None = None


EngineFactory = Callable[[ScenarioSpec, PlantRef], RunEngine]


def in_process_engine(spec: ScenarioSpec, plant: PlantRef) -> RunEngine:
    """The in-process driver (controller and FMU in the calling thread)."""
    if plant.remote is not None:
        raise ValueError("a remote plant node flies only with the process engine (QUADFTC_ENGINE=process)")
    return InProcessRun(spec, fmu_path=plant.fmu_path, mapping=plant.mapping)


def process_engine(spec: ScenarioSpec, plant: PlantRef) -> RunEngine:
    """The default: the plant node in a process of its own, the loops in this one, over Zenoh on
    loopback (an FMU is native code: its crash fails the run, not the service)."""
    if plant.remote is not None:
        options = ZenohOptions(plant=plant.remote, session=plant.session)
    else:
        options = ZenohOptions(separate_process=True)
    return ZenohRun(spec, fmu_path=plant.fmu_path, mapping=plant.mapping, options=options)


def run_process_engine(spec: ScenarioSpec, plant: PlantRef) -> RunEngine:
    """A real-time run's loops and plant in a process of their own (quadftc.engine.run_process),
    out of the service's interpreter; a remote plant node's run keeps its loops in the service
    (its plant is elsewhere already)."""
    if plant.remote is not None:
        return process_engine(spec, plant)
    return ProcessRun(spec, fmu_path=plant.fmu_path, mapping=plant.mapping)


ENGINES: dict[str, EngineFactory] = {"process": process_engine, "inproc": in_process_engine}
# where the process engine flies real-time runs (Settings.realtime_loops)
REALTIME_ENGINES: dict[str, EngineFactory] = {"own-process": run_process_engine, "service": process_engine}
