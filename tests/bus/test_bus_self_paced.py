"""Real-time runs whose loops keep the wall clock themselves (ZenohRun.self_pace), and the plant
process's imports: what a real-time run costs per step and per start."""

from __future__ import annotations

import subprocess
import sys
import time

import numpy as np
import pytest

from quadftc.engine.inprocess import fly
from quadftc.engine.zenoh import ZenohRun
from quadftc.sim.core import RunStatus, run_to_end
from quadftc.sim.presets import preset
from quadftc.sim.scenario import ScenarioSpec
from quadftc.sim.telemetry import INDEX

SOLVE_MS = INDEX["mpc_solve_ms"]  # the solver's own wall time: measured, never used for control


def test_a_self_paced_run_keeps_the_clock_and_flies_the_lock_step_flight(quadrotor_fmu):
    data = preset("paper-fault").model_dump()
    data["duration_s"] = 1.0  # 50 steps of 20 ms, the faults half way
    for fault in data["faults"]:
        fault["at_s"] = 0.5
    spec = ScenarioSpec.model_validate(data)
    reference = fly(spec, fmu_path=quadrotor_fmu)
    run = ZenohRun(spec, fmu_path=quadrotor_fmu)
    pace = 0.02
    run.self_pace(pace)
    assert run.ready()  # nothing started yet: the first step() starts the loops
    lateness = []
    t0 = None
    while run.step() is not None:
        if t0 is None:
            t0 = time.perf_counter()  # row 0 comes when the plant is up: the clock starts there
        lateness.append(run.row_late_s)
    wall = time.perf_counter() - t0
    run.close()
    assert run.status is RunStatus.finished, run.error
    keep = [i for i in range(reference.telemetry.data.shape[1]) if i != SOLVE_MS]
    # the plant waits for every command, so keeping the clock cannot change the flight
    assert np.array_equal(run.telemetry.data[:, keep], reference.telemetry.data[:, keep], equal_nan=True)
    assert lateness[0] is None and all(late is not None for late in lateness[1:])
    assert min(lateness[1:]) >= 0.0  # a row is never made before its step is due
    assert wall >= (len(lateness) - 1) * pace * 0.98  # 49 steps of 20 ms after row 0 (timer rounding)


def test_pacing_must_be_set_before_the_run_flies(quadrotor_fmu):
    data = preset("paper-nominal").model_dump()
    data["duration_s"] = 0.2
    run = ZenohRun(ScenarioSpec.model_validate(data), fmu_path=quadrotor_fmu)
    run.step()
    try:
        with pytest.raises(RuntimeError, match="before the first step"):
            run.self_pace(0.02)
        run_to_end(run)
        assert run.status is RunStatus.finished, run.error
    finally:
        run.close()


def test_a_plant_process_does_not_import_the_controller():
    # what a spawned plant process imports to serve a run (quadftc.bus.embedded's entry point and
    # the FMU factory): without the controller's loops and CasADi, each start costs a third less
    # CPU (the controller's configuration, which the vehicle's description uses, is light)
    code = (
        "import sys, quadftc.bus.embedded, quadftc.plant.fmu_factory, quadftc.plant.runner; "
        "print(sorted(m for m in sys.modules if m.split('.')[0] == 'casadi' or m.startswith("
        "('quadftc.control.mpc', 'quadftc.control.outer', 'quadftc.control.inner', 'quadftc.control.controller'))))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True)
    assert out.stdout.strip() == "[]", out.stdout


def test_the_messages_still_give_the_controller_types():
    from quadftc.bus import messages
    from quadftc.control.mpc import MPCStats
    from quadftc.control.outer import OuterSample

    assert messages.OuterSample is OuterSample and messages.MPCStats is MPCStats
