"""Flying the studies: the transport (Zenoh lock-step, or the in-process driver) and the Dask
engine (quadftc.campaign.cluster: an embedded local cluster of worker processes, or a running
scheduler's workers) with a progress bar on stderr.

The lock-step Zenoh co-simulation (`quadftc.engine.zenoh.fly_zenoh`) reproduces the in-process
driver sample for sample, so the transport changes the wall time, never a number; nor does the
worker a run is flown on.
"""

from __future__ import annotations

import functools
import traceback
from dataclasses import dataclass, field
from typing import Self

from quadftc.campaign.cluster import DaskEngine, default_workers
from quadftc.campaign.flight import TRANSPORTS, fly_function
from quadftc.campaign.progress import Bar
from quadftc.campaign.shipping import ShipFiles, local_path, shipped_name, solver_libraries
from quadftc.campaign.verdict import post_fault_extras
from quadftc.reproduce.studies import Run
from quadftc.sim.core import RunStatus
from quadftc.types import FloatArray

NOTES = {
    "inproc": "in-process driver (quadftc.engine.inprocess.fly), as requested",
    "zenoh": "Zenoh lock-step co-simulation (quadftc.engine.zenoh.fly_zenoh): the loops "
    "and the plant node on one Zenoh session in each worker process (the worker already is a "
    "process of its own, pinned to a CPU of its own), every command and state a Zenoh sample "
    "handed over inside the session, without a socket",
}
default_jobs = default_workers  # the reproduction's name for it


@dataclass(frozen=True)
class Transport:
    """What flies the runs: `name` (one of TRANSPORTS) and a sentence for the report."""

    name: str
    note: str


def resolve_transport(name: str) -> Transport:
    if name not in TRANSPORTS:
        raise ValueError(f"unknown transport {name!r}; choose one of {', '.join(TRANSPORTS)}")
    return Transport(name, NOTES[name])


@dataclass
class Outcome:
    """What a worker sends back: the run's metrics (the driver's, unchanged), extras computed
    from its telemetry after the fault, and the telemetry itself for figure runs."""

    name: str
    spec: dict
    status: str
    error: str | None
    metrics: dict
    extra: dict
    wall_s: float
    telemetry: FloatArray | None = field(default=None, repr=False)

    @property
    def ok(self) -> bool:
        return self.status == RunStatus.finished


def fly_one(run: Run, transport: str, fmu_path: str | None) -> Outcome:
    """Fly one run (in a worker). A flight that raises comes back as status 'error' with its
    traceback, counted and reported; it never takes the whole reproduction down."""

    spec_dump = run.spec.model_dump()
    try:
        result = fly_function(transport)(run.spec, fmu_path=fmu_path)
    except Exception:
        return Outcome(run.name, spec_dump, "error", traceback.format_exc(limit=8), {}, {}, 0.0)
    cfg = run.spec.controller_config
    data = result.telemetry.data
    extra = post_fault_extras(data, run.spec.first_fault_s, cfg.params.hover_thrust, cfg.bounds.uT_halfwidth)
    return Outcome(
        run.name,
        spec_dump,
        result.status.value,
        result.error,
        result.metrics,
        extra,
        result.wall_s,
        data.copy() if run.keep else None,
    )


def fly_shipped(run: Run, transport: str, fmu: str) -> Outcome:
    """fly_one on a Dask worker, the FMU found by its shipped name (quadftc.campaign.shipping)."""
    return fly_one(run, transport, str(local_path(fmu)))


class Pool:
    """Runs batches of flights on the Dask engine: `jobs` worker processes of an embedded local
    cluster, or the workers of a running `scheduler` (each worker builds the MPC solver it needs
    once and reuses it; the FMU and the compiled solvers are shipped to it). One job and no
    scheduler: the flights are flown in this process, one after the other."""

    def __init__(
        self,
        jobs: int,
        transport: Transport,
        fmu_path: str | None = None,
        progress: bool = True,
        scheduler: str | None = None,
    ):
        if not (isinstance(jobs, int) and jobs >= 1):
            raise ValueError(f"jobs must be a positive integer, got {jobs!r}")
        self.jobs, self.transport, self.fmu_path = jobs, transport, fmu_path
        self.flown = 0
        self._bar = Bar(progress)
        self._engine = None
        if jobs > 1 or scheduler:
            if fmu_path is None:
                raise ValueError("the Dask engine needs the FMU's path, to ship it to the workers")
            self._engine = DaskEngine(scheduler=scheduler, workers=None if scheduler else jobs)

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def describe(self) -> dict:
        """What flies the runs (metrics.json's meta.engine)."""
        if self._engine is None:
            return {"name": "in-process", "workers": 1}
        return self._engine.describe()

    def close(self) -> None:
        if self._engine is not None:
            self._engine.close()
            self._engine = None
        self._bar.close()

    def run(self, runs: list[Run], what: str = "reproduce") -> dict[str, Outcome]:
        """Fly every run of the batch; returns the outcomes by run name (names must be unique)."""
        names = [r.name for r in runs]
        if len(set(names)) != len(names):
            raise ValueError("run names in one batch must be unique")
        self._bar.grow(len(runs), what)
        out: dict[str, Outcome] = {}
        if self._engine is None:
            for run in runs:
                out[run.name] = fly_one(run, self.transport.name, self.fmu_path)
                self._bar.tick()
        else:
            for run, outcome in self._fly_on_engine(self._engine, runs):
                out[run.name] = outcome if isinstance(outcome, Outcome) else _lost(run, outcome)
                self._bar.tick()
        self.flown += len(runs)
        return {name: out[name] for name in names}

    def _fly_on_engine(self, engine: DaskEngine, runs: list[Run]):
        """(run, outcome) as each finishes, longest first (figure runs carry 40 s flights and
        the telemetry) for a short tail."""
        from pathlib import Path

        fmu = Path(str(self.fmu_path))
        solvers = {name: path.read_bytes() for name, path in solver_libraries(r.spec for r in runs).items()}
        engine.ship(ShipFiles({shipped_name(fmu): fmu.read_bytes()}, solvers))
        order = sorted(runs, key=lambda r: (-r.spec.duration_s, not r.keep))
        transport, name = self.transport.name, shipped_name(fmu)
        return engine.map_unordered(functools.partial(fly_shipped, transport=transport, fmu=name), order)


def _lost(run: Run, exc: BaseException) -> Outcome:
    """The outcome of a run whose worker died under it, every time the scheduler tried."""
    return Outcome(run.name, run.spec.model_dump(), "error", f"{type(exc).__name__}: {exc}", {}, {}, 0.0)
