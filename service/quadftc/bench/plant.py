"""Plant step benchmark: the cost of one 20 ms plant step through the FMU, against a baseline.

Measured in one process, per step, with time.perf_counter_ns:
  * plant_step: FmuPlant.step (fmi2SetReal + fmi2DoStep + fmi2GetReal + building the PlantState);
  * fmi_calls: the same three FMI calls on a bare fmpy FMU2Slave (what the runner adds on top);
  * numpy_rk4 (baseline): the same model and RK4 (20 x 1 ms substeps) in pure numpy
    (quadftc/plant/reference.py).
Reports median and p99 in microseconds and the ratio numpy / plant_step.
Run: quadftc bench plant [--quick]
"""

from __future__ import annotations

import argparse
import json
import shutil
import time

import numpy as np

from quadftc.params import INNER_PERIOD_S, QuadrotorParams
from quadftc.plant import mapping as sig
from quadftc.plant.interface import InitialState
from quadftc.plant.reference import ReferencePlant
from quadftc.plant.runner import FmuPlant
from quadftc.types import FloatArray

DT = INNER_PERIOD_S  # the paper's inner-loop period [s]


def _stats(ns: list[int]) -> dict[str, float]:
    us = np.asarray(ns, float) / 1e3
    return {"median_us": float(np.median(us)), "p99_us": float(np.percentile(us, 99)), "n": len(ns)}


def _commands(n: int) -> FloatArray:
    P = QuadrotorParams()
    return P.m * P.g / 4 + 0.05 * np.random.default_rng(0).standard_normal((n, 4))


def _time_plant(fmu_path, cmds) -> list[int]:
    out = []
    with FmuPlant(fmu_path, dt=DT, initial=InitialState(p=np.array([0.0, 0.0, 20.0]))) as plant:
        for c in cmds[:50]:  # warm-up: caches, first-call paths
            plant.step(c)
        for c in cmds:
            t0 = time.perf_counter_ns()
            plant.step(c)
            out.append(time.perf_counter_ns() - t0)
    return out


def _time_raw_fmi(fmu_path, cmds) -> list[int]:
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave, fmi2Real, fmi2True, fmi2ValueReference

    md = read_model_description(str(fmu_path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    outs = [*sig.STATE, *sig.APPLIED_WRENCH, *sig.MASS]
    unzipdir = extract(str(fmu_path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=md.coSimulation.modelIdentifier)
    try:
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        in_vr = (fmi2ValueReference * 4)(*[vr[n] for n in sig.ROTOR_COMMANDS])
        out_vr = (fmi2ValueReference * len(outs))(*[vr[n] for n in outs])
        in_buf, out_buf = (fmi2Real * 4)(), (fmi2Real * len(outs))()
        c, times = fmu.component, []
        for k, cmd in enumerate(cmds):
            in_buf[:] = cmd.tolist()
            t0 = time.perf_counter_ns()
            fmu.fmi2SetReal(c, in_vr, 4, in_buf)
            fmu.fmi2DoStep(c, k * DT, DT, fmi2True)
            fmu.fmi2GetReal(c, out_vr, len(outs), out_buf)
            times.append(time.perf_counter_ns() - t0)
        fmu.terminate()
        return times
    finally:
        fmu.freeInstance()
        shutil.rmtree(unzipdir, ignore_errors=True)


def _time_numpy(cmds) -> list[int]:
    ref = ReferencePlant(initial=InitialState(p=np.array([0.0, 0.0, 20.0])))
    out = []
    for c in cmds:
        t0 = time.perf_counter_ns()
        ref.step(c, DT)
        out.append(time.perf_counter_ns() - t0)
    return out


def run(quick: bool = False) -> dict:
    """Median and p99 per 20 ms step [us] of the FMU plant, the bare FMI calls and numpy RK4."""
    from quadftc.plant.build import default_fmu

    fmu_path = default_fmu()
    n = 300 if quick else 3000  # 3000 steps = two 30 s flights
    n_np = 30 if quick else 300  # the numpy baseline is much slower per step; fewer samples keep the run short
    cmds = _commands(n)
    plant = _stats(_time_plant(fmu_path, cmds))
    raw = _stats(_time_raw_fmi(fmu_path, cmds))
    base = _stats(_time_numpy(cmds[:n_np]))
    return {
        "what": "plant step (20 ms, 20 x 1 ms RK4 substeps)",
        "plant_step": plant,
        "fmi_calls": raw,
        "numpy_rk4": base,
        "ratio_numpy_over_plant_step": base["median_us"] / plant["median_us"],
        "flight_30s_ms": plant["median_us"] * 1500 / 1e3,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    print(json.dumps(run(quick=ap.parse_args(argv).quick), indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
