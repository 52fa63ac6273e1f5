"""The in-process co-simulation driver: controller and FMU in one deterministic loop.

This is the reference that every other transport (Zenoh, the service) must reproduce sample for
sample. It is stepwise (`InProcessRun.step`) so that a service can fly it in a thread, inject
faults while it flies and stop it; `fly(spec)` runs it to the end.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from quadftc.plant.interface import Faults, InitialState, PlantError, PlantState
from quadftc.sim.binding import build_controller, controller_config, make_reference, metrics_bounds
from quadftc.sim.faults import FaultSchedule
from quadftc.sim.metrics import compute_metrics
from quadftc.sim.rows import telemetry_row
from quadftc.sim.scenario import FaultSpec, ScenarioSpec
from quadftc.sim.telemetry import Telemetry


class RunStatus(str, Enum):
    created = "created"
    running = "running"
    finished = "finished"
    stopped = "stopped"
    failed = "failed"


@dataclass
class RunResult:
    spec: ScenarioSpec
    telemetry: Telemetry
    metrics: dict
    status: RunStatus
    error: str | None = None
    events: list[dict] = field(default_factory=list)
    wall_s: float = 0.0


def initial_state(spec: ScenarioSpec) -> InitialState:
    i = spec.initial
    return InitialState(
        p=np.array(i.p, float), v=np.array(i.v, float), q=np.array(i.q, float), omega=np.array(i.omega, float)
    )


def fault_event(spec: FaultSpec, k: int, dt: float) -> dict:
    """The event record of a fault taking effect at step k."""
    return {"kind": spec.kind, "k": k, "t": k * dt, "params": spec.model_dump(exclude={"kind", "at_s"})}


def telemetry_metrics(tel: Telemetry, cfg, t_fault: float | None) -> dict:
    """The run metrics over the rows flown so far; MPC statistics from the outer-step rows."""
    outer = tel.col("outer") == 1.0
    return compute_metrics(
        t=tel.col("t"),
        p=tel.vec("p"),
        pd=tel.vec("pd"),
        uT=tel.col("uT"),
        u_tau=tel.vec("u_tau"),
        q=tel.vec("q"),
        solve_ms=tel.col("mpc_solve_ms")[outer],
        fallbacks=tel.col("mpc_fallback")[outer],
        relaxed=tel.col("mpc_relaxed")[outer],
        bounds=metrics_bounds(cfg),
        t_fault=t_fault,
    )


def run_to_end(engine) -> RunResult:
    """Step any run engine (in-process or Zenoh) to its end, then close it."""
    start = time.perf_counter()
    try:
        while not engine.done:
            engine.step()
    finally:
        engine.close()
    return RunResult(
        engine.spec,
        engine.telemetry,
        engine.metrics(),
        engine.status,
        engine.error,
        engine.events,
        time.perf_counter() - start,
    )


def open_default_plant(spec: ScenarioSpec, dt: float, fmu_path=None, mapping=None):
    from quadftc.plant.runner import FmuPlant  # I/O at the edge: only the driver touches the FMU

    return FmuPlant(fmu_path, mapping=mapping, dt=dt, initial=initial_state(spec))


class RunCore:
    """What every run engine (in-process, Zenoh) holds alike: the controller built from the spec,
    the fault schedule, the telemetry, the events, the status; and how it fails and scores."""

    def __init__(self, spec: ScenarioSpec):
        self.spec = spec
        self.cfg = controller_config(spec)
        self.dt = self.cfg.dt
        self.n_steps = int(round(spec.duration_s / self.dt))
        self.reference = make_reference(spec.reference)
        self.controller = build_controller(self.cfg, self.reference)
        self.schedule = FaultSchedule(spec.faults, self.dt)
        self.telemetry = Telemetry(self.n_steps + 1)
        self.events: list[dict] = [fault_event(f, k, self.dt) for f, k in zip(spec.faults, self.schedule.steps())]
        self.status = RunStatus.created
        self.error: str | None = None

    @property
    def done(self) -> bool:
        return self.status in (RunStatus.finished, RunStatus.stopped, RunStatus.failed)

    def metrics(self) -> dict:
        return telemetry_metrics(self.telemetry, self.cfg, self.spec.first_fault_s)

    def fail(self, reason: str) -> None:
        self.status, self.error = RunStatus.failed, reason
        self.events.append({"kind": "run_failed", "k": self.k, "t": self.k * self.dt, "params": {"reason": reason}})

    def run(self) -> RunResult:
        return run_to_end(self)


class InProcessRun(RunCore):
    """One run: `step()` advances one inner step Δ; `add_fault()` schedules a fault while it flies."""

    def __init__(self, spec: ScenarioSpec, plant=None, fmu_path=None, mapping=None):
        super().__init__(spec)
        self.plant = plant if plant is not None else open_default_plant(spec, self.dt, fmu_path, mapping)
        self._state: PlantState = self.plant.state()
        self._faults_key = Faults().key()
        self._faults = Faults()

    @property
    def k(self) -> int:
        return self._state.k

    def add_fault(self, spec: FaultSpec) -> dict:
        """Schedule a fault (now if at_s is None); returns its event record."""
        k = self.schedule.add(spec, now_k=self.k)
        event = fault_event(spec, k, self.dt)
        self.events.append(event)
        return event

    def step(self) -> np.ndarray | None:
        """Advance one inner step; returns the telemetry row of step k (None once done)."""
        if self.done:
            return None
        self.status = RunStatus.running
        k, state = self.k, self._state
        faults = self.schedule.faults_at(k)
        key = faults.key()
        if key != self._faults_key:
            self.plant.set_faults(faults)
            self._faults_key, self._faults = key, faults
        ctrl = self.controller.step(k, state.p, state.v, state.q, state.omega)
        row = telemetry_row(k, self.dt, state, ctrl, self.reference, self._faults, self.cfg)
        self.telemetry.append(row)
        try:
            self._state = self.plant.step(ctrl.rotors)
        except PlantError as exc:  # the data so far is kept; the run ends as failed
            self.fail(f"plant step {k} failed: {exc}")
            return row
        if self.k >= self.n_steps:
            self.status = RunStatus.finished
        return row

    def stop(self) -> None:
        if not self.done:
            self.status = RunStatus.stopped

    def close(self) -> None:
        close = getattr(self.plant, "close", None)
        if close:
            close()


def fly(spec: ScenarioSpec, fmu_path=None, mapping=None, plant=None) -> RunResult:
    """Fly `spec` to the end in-process and return telemetry and metrics."""
    return InProcessRun(spec, plant=plant, fmu_path=fmu_path, mapping=mapping).run()
