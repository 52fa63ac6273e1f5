"""The in-process engine: controller and FMU in one deterministic loop.

This is the reference that every other engine (Zenoh) must reproduce sample for sample. It is
stepwise (`InProcessRun.step`) so that a service can fly it in a thread, inject faults while it
flies and stop it; `fly(spec)` runs it to the end.
"""

from __future__ import annotations

from quadftc.plant.fmu_factory import FmuFactory
from quadftc.plant.interface import Faults, PlantError, PlantState
from quadftc.sim.core import RunCore, RunResult, RunStatus, initial_state
from quadftc.sim.rows import telemetry_row
from quadftc.sim.scenario import FaultSpec, ScenarioSpec
from quadftc.types import FloatArray


class InProcessRun(RunCore):
    """One run: `step()` advances one inner step Δ; `add_fault()` schedules a fault while it flies."""

    def __init__(self, spec: ScenarioSpec, plant=None, fmu_path=None, mapping=None):
        super().__init__(spec)
        if plant is None:  # fmpy loads in open(): only where an FMU is flown
            plant = FmuFactory(fmu_path, mapping).open(self.dt, initial_state(spec))
        self.plant = plant
        self._state: PlantState = self.plant.state()
        self._faults_key = Faults().key()
        self._faults = Faults()

    @property
    def k(self) -> int:
        return self._state.k

    def add_fault(self, spec: FaultSpec) -> dict:
        """Schedule a fault (now if at_s is None); returns its event record."""
        k = self.schedule.add(spec, now_k=self.k)
        return self.record_fault(spec, k)

    def step(self) -> FloatArray | None:
        """Advance one inner step; returns the telemetry row of step k (None once done)."""
        if self.done:
            return None
        self.status = RunStatus.running
        k, state = self.k, self._state
        if self.state_lost(k, state.p, state.v, state.q, state.omega):
            return None
        faults = self.schedule.faults_at(k)
        if faults is not self._faults:  # the schedule answers with the same object while nothing changes
            key = faults.key()
            if key != self._faults_key:
                self.plant.set_faults(faults)
                self._faults_key = key
            self._faults = faults
        ctrl = self.controller.step(k, state.p, state.v, state.q, state.omega)
        row = telemetry_row(k, self.dt, state, ctrl, self.reference, self._faults, self.cfg)
        self.telemetry.append(row)
        if self.observe(row):  # lost: the run ends at this row
            return row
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
