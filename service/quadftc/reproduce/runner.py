"""Flying the studies: the transport (Zenoh lock-step, or the in-process driver) and a pool of
worker processes (spawn context) with a progress bar on stderr.

The lock-step Zenoh co-simulation (`quadftc.engine.zenoh.fly_zenoh`) reproduces the in-process
driver sample for sample, so the transport changes the wall time, never a number.
"""

from __future__ import annotations

import functools
import os
import sys
import traceback
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from multiprocessing import get_context
from typing import Self

import numpy as np

from quadftc.reproduce.studies import Run
from quadftc.sim.core import RunStatus
from quadftc.types import FloatArray

TRANSPORTS = ("inproc", "zenoh")
NOTES = {
    "inproc": "in-process driver (quadftc.engine.inprocess.fly), as requested",
    "zenoh": "Zenoh lock-step co-simulation (quadftc.engine.zenoh.fly_zenoh): the loops "
    "and the plant node as Zenoh peers on loopback, the plant node in a thread of each worker "
    "process (the worker already is a process of its own)",
}


@dataclass(frozen=True)
class Transport:
    """What flies the runs: `name` (one of TRANSPORTS) and a sentence for the report."""

    name: str
    note: str


def resolve_transport(name: str) -> Transport:
    if name not in TRANSPORTS:
        raise ValueError(f"unknown transport {name!r}; choose one of {', '.join(TRANSPORTS)}")
    return Transport(name, NOTES[name])


def _fly_function(transport: str):
    if transport == "zenoh":
        from quadftc.engine.zenoh import fly_zenoh

        # CHOICE: no extra plant process per flight (it doubles a flight's wall time); the
        # messages still take the lock-step path, and the worker isolates the FMU already.
        return functools.partial(fly_zenoh, separate_process=False)
    from quadftc.engine.inprocess import fly

    return fly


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


def post_fault_extras(data: FloatArray, t_fault: float | None, hover_thrust: float, uT_halfwidth: float) -> dict:
    """Counts the driver's metrics do not split at the fault: MPC solves, fallbacks and (18e)
    relaxations after it, the fraction of inner steps with u_T on the bound of Omega_T, and the
    largest tilt. `data` is a telemetry table (quadftc/sim/telemetry.py COLUMNS)."""
    from quadftc.sim.telemetry import INDEX, span

    t = data[:, INDEX["t"]]
    q = data[:, span("q")]
    finite = bool(np.all(np.isfinite(data[:, span("p")])) and np.all(np.isfinite(q)))
    tilt = np.linalg.norm(q, axis=1)
    extra = {"finite": finite, "max_tilt_deg": float(np.degrees(np.nanmax(tilt))) if tilt.size else None}
    after = np.ones(t.shape, bool) if t_fault is None else t >= t_fault
    outer = (data[:, INDEX["outer"]] == 1.0) & after
    uT = data[:, INDEX["uT"]]
    on_bound = np.abs(uT - hover_thrust) >= uT_halfwidth * (1.0 - 1e-9)
    extra.update(
        {
            "solves_after": int(outer.sum()),
            "fallbacks_after": int(data[outer, INDEX["mpc_fallback"]].sum()),
            "relaxed_after": int(data[outer, INDEX["mpc_relaxed"]].sum()),
            "thrust_on_bound_frac_after": float(on_bound[after].mean()) if after.any() else None,
        }
    )
    return extra


def fly_one(run: Run, transport: str, fmu_path: str | None) -> Outcome:
    """Fly one run (in a worker). A flight that raises comes back as status 'error' with its
    traceback, counted and reported; it never takes the whole reproduction down."""

    spec_dump = run.spec.model_dump()
    try:
        result = _fly_function(transport)(run.spec, fmu_path=fmu_path)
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


def default_jobs() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


@dataclass
class _TextBar:
    """The plain text bar's counts, for where tqdm is missing."""

    done: int = 0
    total: int = 0
    what: str = "reproduce"

    def draw(self) -> None:
        filled = int(30 * self.done / self.total) if self.total else 0
        sys.stderr.write(f"\r{self.what}: [{'#' * filled}{'.' * (30 - filled)}] {self.done}/{self.total} runs")
        sys.stderr.flush()


class _Bar:
    """A progress bar on stderr when asked for (tqdm, or a plain text bar where tqdm is missing);
    its total grows with each batch."""

    def __init__(self, enabled: bool):
        self._bar = None
        self._plain: _TextBar | None = None
        if not enabled:
            return
        try:
            from tqdm import tqdm
        except ImportError:
            self._plain = _TextBar()
        else:
            self._bar = tqdm(total=0, desc="reproduce", unit="run", file=sys.stderr, dynamic_ncols=True)

    def grow(self, n: int, what: str) -> None:
        if self._bar is not None:
            self._bar.total += n
            self._bar.set_description(what)
            self._bar.refresh()
        elif self._plain is not None:
            self._plain.total += n
            self._plain.what = what
            self._plain.draw()

    def tick(self) -> None:
        if self._bar is not None:
            self._bar.update(1)
        elif self._plain is not None:
            self._plain.done += 1
            self._plain.draw()

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
        elif self._plain is not None:
            sys.stderr.write("\n")


class Pool:
    """Runs batches of flights on `jobs` worker processes (spawn: no state leaks from the parent;
    each worker builds the FMU instance and the MPC solver it needs once and reuses them)."""

    def __init__(self, jobs: int, transport: Transport, fmu_path: str | None = None, progress: bool = True):
        if not (isinstance(jobs, int) and jobs >= 1):
            raise ValueError(f"jobs must be a positive integer, got {jobs!r}")
        self.jobs, self.transport, self.fmu_path = jobs, transport, fmu_path
        self.flown = 0
        self._bar = _Bar(progress)
        self._executor = None if jobs == 1 else ProcessPoolExecutor(max_workers=jobs, mp_context=get_context("spawn"))

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        if self._executor is not None:
            self._executor.shutdown(wait=True, cancel_futures=True)
            self._executor = None
        self._bar.close()

    def run(self, runs: list[Run], what: str = "reproduce") -> dict[str, Outcome]:
        """Fly every run of the batch; returns the outcomes by run name (names must be unique)."""
        names = [r.name for r in runs]
        if len(set(names)) != len(names):
            raise ValueError("run names in one batch must be unique")
        self._bar.grow(len(runs), what)
        out: dict[str, Outcome] = {}
        if self._executor is None:
            for run in runs:
                out[run.name] = fly_one(run, self.transport.name, self.fmu_path)
                self._bar.tick()
        else:
            # Longest first (figure runs carry 40 s flights and the telemetry) for a short tail.
            order = sorted(runs, key=lambda r: (-r.spec.duration_s, not r.keep))
            pending = {self._executor.submit(fly_one, r, self.transport.name, self.fmu_path) for r in order}
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for fut in done:
                    outcome = fut.result()
                    out[outcome.name] = outcome
                    self._bar.tick()
        self.flown += len(runs)
        return {name: out[name] for name in names}
