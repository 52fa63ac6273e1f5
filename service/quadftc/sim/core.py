"""What every run engine holds alike: the controller built from the spec, the fault schedule, the
telemetry, the events and the status (`RunStatus`, from quadftc.sim.status); how a run fails,
is lost and is scored. The engines themselves (in-process, Zenoh) live in
quadftc.engine.
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from quadftc.control.config import ControllerConfig
from quadftc.control.outer import OuterLoop
from quadftc.plant.interface import InitialState
from quadftc.plant.mapping import INITIAL_STATE
from quadftc.sim.binding import build_controller, constraint_limits, make_reference, path_duration
from quadftc.sim.faults import FaultSchedule
from quadftc.sim.metrics import AppliedFault, compute_metrics
from quadftc.sim.scenario import FaultSpec, ScenarioSpec, VehicleSpec
from quadftc.sim.status import LIVE_STATUSES as LIVE_STATUSES  # re-exported: the engines' and API's import
from quadftc.sim.status import RunStatus as RunStatus
from quadftc.sim.telemetry import Telemetry
from quadftc.sim.verdict import verdict
from quadftc.sim.watch import RunWatch, ground_height, state_finite
from quadftc.types import FloatArray


@dataclass
class RunResult:
    spec: ScenarioSpec
    telemetry: Telemetry
    metrics: dict[str, Any]
    status: RunStatus
    error: str | None = None
    events: list[dict[str, Any]] = field(default_factory=list)
    wall_s: float = 0.0


def initial_state(spec: ScenarioSpec) -> InitialState:
    """The spec's start; without one, on its reference at t = 0: p_d(0), its velocity, level, no rotation."""
    i = spec.initial
    if i is None:
        p, v, _ = make_reference(spec.reference).eval(0.0)
        return InitialState(p=np.array(p, float), v=np.array(v, float), q=np.zeros(3), omega=np.zeros(3))
    return InitialState(
        p=np.array(i.p, float), v=np.array(i.v, float), q=np.array(i.q, float), omega=np.array(i.omega, float)
    )


def start_refusal(spec: ScenarioSpec, missing_initial: Iterable[str], plant: str) -> str | None:
    """Why a plant without the initial-state parameters `missing_initial` cannot start `spec`
    (a non-zero start value it cannot be told), or None if it can."""
    x0 = initial_state(spec)
    values = np.concatenate([x0.p, x0.v, x0.q, x0.omega])
    missing = set(missing_initial)
    cannot = [f"{s} = {x:g}" for s, x in zip(INITIAL_STATE, values) if s in missing and x != 0.0]
    if not cannot:
        return None
    return (
        f"plant {plant} cannot start this run: it has no initial-state parameters for "
        f"{', '.join(cannot)} (its mapping names none)"
    )


def fault_event(spec: FaultSpec, k: int, dt: float, requested_t: float | None = None) -> dict[str, Any]:
    """The event record of a fault taking effect at step k; `requested_t`: the at_s it was asked
    for, where it takes effect later than that."""
    event = {"kind": spec.kind, "k": k, "t": k * dt, "params": spec.model_dump(exclude={"kind", "at_s"})}
    if requested_t is not None:
        event["requested_t"] = requested_t
    return event


def telemetry_metrics(
    tel: Telemetry, cfg: ControllerConfig, t_fault: float | None, faults: list[AppliedFault] | None = None
) -> dict[str, Any]:
    """The run metrics over the rows flown so far; MPC statistics from the outer-step rows."""
    # the rows of MPC solves: the outer steps, none for a controller without an MPC
    outer_sample = tel.col("outer") == 1.0
    outer = outer_sample & (cfg.kind == "lmpc")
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
        limits=constraint_limits(cfg),
        t_fault=t_fault,
        faults=faults,
        solve_t=tel.col("t")[outer],
        outer_uT=tel.col("uT")[outer_sample],
    )


def run_to_end(engine: RunCore) -> RunResult:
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


class RunCore(ABC):
    """What every run engine (in-process, Zenoh) holds alike: the controller built from the spec,
    the fault schedule, the telemetry, the events, the status; and how it fails and scores. Each
    engine flies its steps its own way (`k`, `step`, `close`)."""

    def __init__(self, spec: ScenarioSpec):
        self.spec = spec
        self.cfg = spec.controller_config
        self.dt = self.cfg.dt
        self.n_steps = int(round(spec.duration_s / self.dt))
        self.reference = make_reference(spec.reference)
        self.controller = build_controller(self.cfg, self.reference)
        self.schedule = FaultSchedule(spec.faults, self.dt)
        self.telemetry = Telemetry(self.n_steps + 1)
        self.events: list[dict[str, Any]] = []
        # every fault event with its step and time, scheduled or added while flying; the metrics
        # count those whose step was flown
        self._fault_log: list[tuple[int, AppliedFault]] = []
        for f, k in zip(spec.faults, self.schedule.steps()):
            self.record_fault(f, k)
        self.status = RunStatus.created
        self.error: str | None = None
        whole_path = max(spec.duration_s, path_duration(self.reference))
        ground = ground_height(spec.lost_when, self.reference, whole_path, self.dt)
        self.watch = RunWatch(spec.lost_when, ground, self.cfg)
        self.lost_reason: str | None = None

    @property
    @abstractmethod
    def k(self) -> int:
        """The next step to fly."""

    @abstractmethod
    def step(self) -> FloatArray | None:
        """Fly step k; its telemetry row (COLUMNS order), or None once done."""

    @abstractmethod
    def close(self) -> None: ...

    @property
    def done(self) -> bool:
        return self.status not in LIVE_STATUSES

    def record_fault(self, spec: FaultSpec, k: int, requested_t: float | None = None) -> dict[str, Any]:
        """Log a fault scheduled at step k (by the spec or while flying); its event record."""
        event = fault_event(spec, k, self.dt, requested_t)
        self.events.append(event)
        # a scheduled time stays as given (the window opens where the spec says); a fault "now"
        # opens at its step's time
        self._fault_log.append((k, AppliedFault(spec.at_s if spec.at_s is not None else k * self.dt, spec.kind)))
        return event

    def applied_faults(self) -> list[AppliedFault]:
        """The fault events whose step has been flown, in time order."""
        flown = self.telemetry.n
        return sorted((f for k, f in self._fault_log if k < flown), key=lambda f: f.at_s)

    def metrics(self) -> dict[str, Any]:
        """The metrics of the rows flown so far, with the verdict as the run stands."""
        applied = self.applied_faults()
        first = next((f.at_s for f in applied if f.kind != "clear"), None)
        m = telemetry_metrics(self.telemetry, self.cfg, first, applied)
        m["outcome"], m["outcome_reason"] = verdict(self.status, m, self.lost_reason)
        m["vehicle"] = self.vehicle_record()
        return m

    def vehicle_record(self) -> dict[str, Any]:
        """The vehicle the controller modelled, each value's source, and how its MPC was solved."""
        record = (self.spec.vehicle or VehicleSpec()).record()
        outer = getattr(self.controller, "outer", None)
        info = outer.mpc.build_info if isinstance(outer, OuterLoop) else None
        if info is not None:
            record["mpc"] = "compiled" if info.compiled else "interpreted"
        else:  # IPOPT, or the PID baseline (no MPC)
            record["mpc"] = self.cfg.mpc.solver if self.cfg.kind == "lmpc" else "none"
        return record

    def observe(self, row: FloatArray) -> bool:
        """Watch a row just added to the telemetry: its saturation events; True (and the run
        lost) when the vehicle is lost at it."""
        events, reason = self.watch.observe(row)
        self.events.extend(events)
        if reason is not None:
            self.lose(int(row[0]), reason)
        return reason is not None

    def state_lost(self, k: int, p: FloatArray, v: FloatArray, q: FloatArray, omega: FloatArray) -> bool:
        """Before the controller reads the state of step k: True (and the run lost) if it is not finite."""
        if state_finite(p, v, q, omega):
            return False
        self.lose(k, f"lost at {k * self.dt:.2f} s: the state is no longer finite")
        return True

    def lose(self, k: int, reason: str) -> None:
        """The vehicle is lost: the run ends here, its status and its error say why."""
        self.status, self.error, self.lost_reason = RunStatus.lost, reason, reason
        self.events.append({"kind": "run_lost", "k": k, "t": k * self.dt, "params": {"reason": reason}})

    def fail(self, reason: str) -> None:
        self.status, self.error = RunStatus.failed, reason
        self.events.append({"kind": "run_failed", "k": self.k, "t": self.k * self.dt, "params": {"reason": reason}})

    def run(self) -> RunResult:
        return run_to_end(self)
