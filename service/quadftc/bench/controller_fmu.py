"""Controller FMU benchmark: one step of the controller FMU (C generated from the controller's
CasADi functions) against one step of the Python controller, and the paper scenario with the
controller and plant FMUs in libcosim.

Measured in one process with time.perf_counter_ns:
  * controller_fmu.inner_step_us / outer_step_us: the controller FMU's step as a master pays for
    it, fmi2SetReal (the measured state) + fmi2GetReal (the rotor commands, computed there:
    direct feedthrough) + fmi2DoStep, along paper-fault flown with the plant FMU in an ordered
    exchange loop; outer steps are those with an MPC solve (k % N == 0). The three calls go to
    the FMU's own entry points (ctypes, preallocated arrays), as a C master calls them;
  * controller_fmu_via_fmpy: the same steps through fmpy's Python wrappers of those functions
    (each looks the function up, checks its status and offers it to a call logger: about a
    microsecond a call that the FMU does not spend), one flight;
  * python.inner_step_us / outer_step_us (baseline): DualRateController.step with the compiled
    SQP, fed the same measured states in the same run;
  * libcosim: the 30 s paper-fault scenario with both FMUs connected in libcosim
    (simulate_until, the fault by an override at 15 s), wall time and its real-time factor;
    the plant FMU alone in libcosim for the same 30 s as the baseline.
Reports medians and p99 in microseconds and the ratios Python / FMU.
Run: quadftc bench controller-fmu [--quick]
"""

from __future__ import annotations

import gc
import shutil
import time
from pathlib import Path

import numpy as np

from quadftc.codegen import SOLVERS
from quadftc.control.config import ControllerConfig
from quadftc.control.controller import DualRateController
from quadftc.control.reference import PaperSpiral
from quadftc.params import FLIGHT_S
from quadftc.sim.presets import PAPER_FAULT_S

TARGETS = {"inner_step_median_us": 10.0, "outer_step_median_us": 50.0, "libcosim_realtime_factor": 1000.0}
STATE = ("p_x", "p_y", "p_z", "v_x", "v_y", "v_z", "phi", "theta", "psi", "omega_x", "omega_y", "omega_z")
ROTORS = ("T1", "T2", "T3", "T4")
FAULT = {"bias_1": 1.0, "bias_4": 1.0, "sigma_T": 0.9, "sigma_tau_x": 0.9, "sigma_tau_y": 0.9, "sigma_tau_z": 0.9}
START = {"p0_x": 11.0, "p0_z": 20.0, "v0_y": 2.0}  # the paper's start


def _stats(ns: list[int]) -> dict[str, float]:
    us = np.asarray(ns, float) / 1e3
    return {"median": float(np.median(us)), "p99": float(np.percentile(us, 99)), "n": len(ns)}


class _Slave:
    """An fmpy FMU2Slave with the value references by name."""

    def __init__(self, path: Path, name: str):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave

        md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.dir = extract(str(path))
        self.fmu = FMU2Slave(
            guid=md.guid, unzipDirectory=self.dir, modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name
        )
        self.fmu.instantiate()
        self.fmu.setupExperiment(startTime=0.0)

    def close(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()
        shutil.rmtree(self.dir, ignore_errors=True)


def _entry_points(slave: _Slave) -> tuple:
    """fmi2SetReal, fmi2GetReal, fmi2DoStep of the FMU's library itself, typed as FMI 2.0 says."""
    from ctypes import POINTER, c_int, c_size_t, c_void_p

    from fmpy.fmi2 import fmi2Boolean, fmi2Real, fmi2ValueReference

    dll = slave.fmu.dll
    set_real, get_real, do_step = dll.fmi2SetReal, dll.fmi2GetReal, dll.fmi2DoStep
    for fn in (set_real, get_real):
        fn.argtypes, fn.restype = [c_void_p, POINTER(fmi2ValueReference), c_size_t, POINTER(fmi2Real)], c_int
    do_step.argtypes, do_step.restype = [c_void_p, fmi2Real, fmi2Real, fmi2Boolean], c_int
    return set_real, get_real, do_step


def _fly_fmus(
    plant_fmu: Path, controller_fmu: Path, n: int, cfg: ControllerConfig, via_fmpy: bool = False
) -> tuple[np.ndarray, list[int]]:
    """paper-fault with both FMUs in an ordered exchange loop: (the measured states (n, 12), the
    time of each controller FMU step [ns]); the controller's calls to its entry points, or
    `via_fmpy` through fmpy's wrappers."""
    from fmpy.fmi2 import fmi2Real, fmi2True, fmi2ValueReference

    plant, ctrl = _Slave(plant_fmu, "plant"), _Slave(controller_fmu, "controller")
    try:
        plant.fmu.setReal([plant.vr[k] for k in START], list(START.values()))
        ctrl.fmu.setBoolean([ctrl.vr["reference_spiral"]], [True])
        for s in (plant, ctrl):
            s.fmu.enterInitializationMode()
            s.fmu.exitInitializationMode()
        x_p = (fmi2ValueReference * 12)(*[plant.vr[k] for k in STATE])
        x_c = (fmi2ValueReference * 12)(*[ctrl.vr[k] for k in STATE])
        r_c = (fmi2ValueReference * 4)(*[ctrl.vr[k] for k in ROTORS])
        r_p = (fmi2ValueReference * 4)(*[plant.vr[k] for k in ROTORS])
        x, rot = (fmi2Real * 12)(), (fmi2Real * 4)()
        p, c = plant.fmu, ctrl.fmu
        set_real, get_real, do_step = (c.fmi2SetReal, c.fmi2GetReal, c.fmi2DoStep) if via_fmpy else _entry_points(ctrl)
        k_fault = int(round(PAPER_FAULT_S / cfg.dt))
        states, times = [], []
        for k in range(n):
            if k == k_fault:
                p.setReal([plant.vr[f] for f in FAULT], list(FAULT.values()))
            p.fmi2GetReal(p.component, x_p, 12, x)
            states.append(list(x))
            t0 = time.perf_counter_ns()
            failed = set_real(c.component, x_c, 12, x) | get_real(c.component, r_c, 4, rot)
            failed |= do_step(c.component, k * cfg.dt, cfg.dt, fmi2True)
            times.append(time.perf_counter_ns() - t0)
            if failed:  # fmpy's wrappers raise; the entry points answer a status, checked outside the timing
                raise RuntimeError(f"the controller FMU's step {k} answered an FMI status other than OK")
            p.fmi2SetReal(p.component, r_p, 4, rot)
            p.fmi2DoStep(p.component, k * cfg.dt, cfg.dt, fmi2True)
        return np.array(states), times
    finally:
        plant.close()
        ctrl.close()


def _time_python(states: np.ndarray, cfg: ControllerConfig) -> list[int]:
    """DualRateController.step on the measured states, each step timed [ns]."""
    ctrl = DualRateController(cfg, PaperSpiral(), solvers=SOLVERS)
    times = []
    for k, x in enumerate(states):
        t0 = time.perf_counter_ns()
        ctrl.step(k, x[0:3], x[3:6], x[6:9], x[9:12])
        times.append(time.perf_counter_ns() - t0)
    return times


def _libcosim_wall(fmus: list[tuple[str, Path]], dt: float, connect: bool) -> float:
    """Wall time [s] of FLIGHT_S in libcosim with these FMUs, the two connected if `connect`."""
    from fmpy import read_model_description
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.ERROR)
    step_ns = int(round(dt * 1e9))
    execution = CosimExecution.from_step_size(step_ns)
    override = CosimManipulator.create_override()
    execution.add_manipulator(override)
    idx, vrs = {}, {}
    for name, path in fmus:
        idx[name] = execution.add_local_slave(CosimLocalSlave(fmu_path=str(path), instance_name=name))
        vrs[name] = {v.name: v.valueReference for v in read_model_description(str(path)).modelVariables}
    for key, value in START.items():
        execution.real_initial_value(idx["plant"], vrs["plant"][key], value)
    if connect:
        execution.boolean_initial_value(idx["controller"], vrs["controller"]["reference_spiral"], True)
        for s in STATE:
            execution.connect_real_variables(idx["plant"], vrs["plant"][s], idx["controller"], vrs["controller"][s])
        for r in ROTORS:
            execution.connect_real_variables(idx["controller"], vrs["controller"][r], idx["plant"], vrs["plant"][r])
    t0 = time.perf_counter()
    execution.simulate_until(int(round(PAPER_FAULT_S * 1e9)))
    override.slave_real_values(idx["plant"], [vrs["plant"][f] for f in FAULT], list(FAULT.values()))
    execution.simulate_until(int(round(FLIGHT_S * 1e9)))
    return time.perf_counter() - t0


def _libcosim(plant_fmu: Path, controller_fmu: Path, cfg: ControllerConfig, reps: int) -> dict:
    """The libcosim flight's wall time and real-time factor, and the plant alone's (the baseline)."""
    try:
        import libcosimpy  # noqa: F401  # the test extra's: the bench reports its absence
    except ImportError:
        return {"skipped": "libcosimpy is not installed (pip install libcosimpy)"}
    both = [_libcosim_wall([("plant", plant_fmu), ("controller", controller_fmu)], cfg.dt, True) for _ in range(reps)]
    plant_only = [_libcosim_wall([("plant", plant_fmu)], cfg.dt, False) for _ in range(reps)]
    wall, base = float(np.median(both)), float(np.median(plant_only))
    return {
        "flight_s": FLIGHT_S,
        "wall_s_median": wall,
        "realtime_factor": FLIGHT_S / wall,
        "plant_only_wall_s_median": base,
        "plant_only_realtime_factor": FLIGHT_S / base,
    }


def run(quick: bool = False) -> dict:
    """Medians and p99 [us] of the controller FMU's steps and the Python controller's, and the
    libcosim flight's wall time."""
    from quadftc.plant.build import default_fmu
    from quadftc.plant.controller_build import build_controller_fmu

    cfg = ControllerConfig.paper()
    plant_fmu, controller_fmu = default_fmu(), build_controller_fmu(cfg)
    n = int(round((10.0 if quick else FLIGHT_S) / cfg.dt))
    reps = 1 if quick else 3
    outer = np.arange(n) % cfg.N == 0
    fmu_ns: list[int] = []
    py_ns: list[int] = []
    gc.disable()  # no collection pauses inside the timed steps
    try:
        for _ in range(reps):
            states, times = _fly_fmus(plant_fmu, controller_fmu, n, cfg)
            fmu_ns += times
            py_ns += _time_python(states, cfg)
        _, fmpy_ns = _fly_fmus(plant_fmu, controller_fmu, n, cfg, via_fmpy=True)
    finally:
        gc.enable()
    outer_all = np.tile(outer, reps)
    fmu_t, py_t, fmpy_t = np.array(fmu_ns), np.array(py_ns), np.array(fmpy_ns)
    res_fmu = {"inner_step_us": _stats(list(fmu_t[~outer_all])), "outer_step_us": _stats(list(fmu_t[outer_all]))}
    res_py = {"inner_step_us": _stats(list(py_t[~outer_all])), "outer_step_us": _stats(list(py_t[outer_all]))}
    res_fmpy = {"inner_step_us": _stats(list(fmpy_t[~outer])), "outer_step_us": _stats(list(fmpy_t[outer]))}
    libcosim = _libcosim(plant_fmu, controller_fmu, cfg, reps)
    ratios = {key: res_py[key]["median"] / res_fmu[key]["median"] for key in ("inner_step_us", "outer_step_us")}
    meets = {
        "inner_step_median_us": res_fmu["inner_step_us"]["median"] <= TARGETS["inner_step_median_us"],
        "outer_step_median_us": res_fmu["outer_step_us"]["median"] <= TARGETS["outer_step_median_us"],
        "libcosim_realtime_factor": libcosim.get("realtime_factor", 0.0) >= TARGETS["libcosim_realtime_factor"],
    }
    return {
        "what": "controller FMU step against the Python controller's, and paper-fault in libcosim",
        "steps": n * reps,
        "controller_fmu": res_fmu,
        "controller_fmu_via_fmpy": res_fmpy,
        "python": res_py,
        "ratio_python_over_fmu": ratios,
        "libcosim": libcosim,
        "targets": TARGETS,
        "meets_targets": meets,
    }


def summary_lines(res: dict) -> list[str]:
    f, p, r, lc = res["controller_fmu"], res["python"], res["ratio_python_over_fmu"], res["libcosim"]
    lines = [f"controller FMU, {res['steps']} steps of paper-fault (median / p99 [us])"]
    for key, label in (("inner_step_us", "inner step"), ("outer_step_us", "step with MPC")):
        lines.append(
            f"  {label:14s} FMU {f[key]['median']:8.1f} / {f[key]['p99']:8.1f}"
            f"   Python {p[key]['median']:8.1f} / {p[key]['p99']:8.1f}   Python/FMU {r[key]:.1f}x"
            f"   (through fmpy's wrappers {res['controller_fmu_via_fmpy'][key]['median']:.1f})"
        )
    if "skipped" in lc:
        lines.append(f"  libcosim: skipped, {lc['skipped']}")
    else:
        lines.append(
            f"  libcosim, both FMUs, {lc['flight_s']:.0f} s: {lc['wall_s_median'] * 1e3:.1f} ms wall"
            f" ({lc['realtime_factor']:.0f}x real time; the plant alone {lc['plant_only_realtime_factor']:.0f}x)"
        )
    met = res["meets_targets"]
    lines.append(
        "  targets: inner <= 10 us "
        + ("met" if met["inner_step_median_us"] else "NOT met")
        + ", MPC step <= 50 us "
        + ("met" if met["outer_step_median_us"] else "NOT met")
        + ", libcosim >= 1000x "
        + ("met" if met["libcosim_realtime_factor"] else "NOT met")
    )
    return lines
