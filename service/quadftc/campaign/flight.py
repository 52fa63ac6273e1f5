"""One flight on a worker: the lock-step run of a scenario through the engines every other
caller uses (the in-process driver, or the Zenoh lock-step co-simulation), judged and returned
as the plain values of one results row."""

from __future__ import annotations

import functools
import threading
import time
import traceback
from dataclasses import dataclass
from typing import Any

from quadftc.campaign.shipping import local_path
from quadftc.campaign.verdict import outcome, post_fault_extras
from quadftc.sim.scenario import ScenarioSpec

TRANSPORTS = ("inproc", "zenoh")


def fly_function(transport: str):
    """The engine's fly(spec, fmu_path=..., mapping=...) for a transport."""
    if transport not in TRANSPORTS:
        raise ValueError(f"unknown transport {transport!r}; choose one of {', '.join(TRANSPORTS)}")
    if transport == "zenoh":
        from quadftc.engine.zenoh import fly_zenoh

        # CHOICE: no extra plant process per flight (it doubles a flight's wall time); the
        # messages still take the lock-step path, and the worker isolates the FMU already.
        return functools.partial(fly_zenoh, separate_process=False)
    from quadftc.engine.inprocess import fly

    return fly


@dataclass(frozen=True)
class FlightTask:
    """What a worker gets: the flight's scenario (JSON), how to fly it, and the shipped names of
    its plant files (quadftc.campaign.shipping)."""

    index: int
    key: str
    spec_json: str
    transport: str
    fmu: str
    mapping: str | None = None


_local = threading.local()  # one FMU instance per worker thread, reset for each flight


def _fly_inproc(spec: ScenarioSpec, fmu: str, mapping: str | None):
    """The in-process driver on this thread's FMU instance (loading an FMU for every flight
    would cost more than the engine's whole overhead)."""
    from quadftc.engine.inprocess import fly
    from quadftc.plant.fmu_factory import FmuFactory
    from quadftc.sim.core import initial_state

    factories = _local.__dict__.setdefault("factories", {})
    factory = factories.get((fmu, mapping))
    if factory is None:
        factory = factories[(fmu, mapping)] = FmuFactory(local_path(fmu), local_path(mapping) if mapping else None)
    plant = factory.open(spec.controller_config.dt, initial_state(spec))
    return fly(spec, plant=_Kept(plant))


class _Kept:
    """The plant with close() held back: the factory keeps the instance for the next flight."""

    def __init__(self, plant):
        self._plant = plant

    def __getattr__(self, name: str) -> Any:
        if name == "close":
            raise AttributeError(name)
        return getattr(self._plant, name)


def fly_task(task: FlightTask) -> dict[str, Any]:
    """Fly one flight; a flight that raises comes back with status 'error' and its traceback."""
    start = time.perf_counter()
    spec = ScenarioSpec.model_validate_json(task.spec_json)
    try:
        if task.transport == "inproc":
            result = _fly_inproc(spec, task.fmu, task.mapping)
        else:
            mapping = local_path(task.mapping) if task.mapping else None
            result = fly_function(task.transport)(spec, fmu_path=local_path(task.fmu), mapping=mapping)
    except Exception:
        return _row(task, "error", traceback.format_exc(limit=8), {}, {}, time.perf_counter() - start)
    cfg = spec.controller_config
    extra = post_fault_extras(
        result.telemetry.data, spec.first_fault_s, cfg.params.hover_thrust, cfg.bounds.uT_halfwidth
    )
    return _row(task, result.status.value, result.error, result.metrics, extra, time.perf_counter() - start)


def _row(task: FlightTask, status: str, error: str | None, metrics: dict, extra: dict, wall_s: float) -> dict:
    verdict, reason = outcome(status, metrics, extra) if status != "error" else ("lost", "the flight raised an error")
    return {
        "flight": task.index,
        "key": task.key,
        "status": status,
        "error": error,
        "wall_s": wall_s,
        "metrics": metrics,
        "extra": extra,
        "outcome": verdict,
        "outcome_reason": reason,
        "worker": _worker_address(),
    }


def _worker_address() -> str | None:
    try:
        from distributed import get_worker

        return str(get_worker().address)
    except ValueError:  # not on a Dask worker (flown in the calling process)
        return None
