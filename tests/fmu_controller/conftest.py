"""The controller FMU, built once per session, and the two FMUs flown together by fmpy.

Unlike the plant FMUs of tests/conftest.py, the controller FMU is built into the user cache
(QUADFTC_CACHE if set): compiling its generated C takes tens of seconds, and the cache's key
(a hash of every source, the generated C included) rebuilds it whenever anything changes."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from quadftc.engine.inprocess import fly
from quadftc.plant.controller_build import build_controller_fmu
from quadftc.sim.core import RunResult
from quadftc.sim.presets import PAPER_FAULT_S, preset

# the names both FMUs share: the plant's state outputs are the controller's inputs
STATE = ("p_x", "p_y", "p_z", "v_x", "v_y", "v_z", "phi", "theta", "psi", "omega_x", "omega_y", "omega_z")
ROTORS = ("T1", "T2", "T3", "T4")
# the controller outputs a flight records besides the rotor commands
RECORDED = ("u_T", "u_tau_x", "u_tau_y", "u_tau_z", "sigma_p_hat", "mpc_solve_ms")
FLAGS = ("outer_updated", "mpc_fallback", "mpc_relaxed")
# Section 6.2.1's fault as the plant FMU's fault inputs
FAULT = {"bias_1": 1.0, "bias_4": 1.0, "sigma_T": 0.9, "sigma_tau_x": 0.9, "sigma_tau_y": 0.9, "sigma_tau_z": 0.9}
START = {"p0_x": 11.0, "p0_z": 20.0, "v0_y": 2.0}  # the paper's start (InitialSpec's default)


@pytest.fixture(scope="session")
def controller_fmu() -> Path:
    return build_controller_fmu()


@pytest.fixture(scope="session")
def run() -> RunResult:
    """`quadftc run --scenario paper-fault`'s flight (the in-process engine it runs), once."""
    return fly(preset("paper-fault"))


def open_slave(path: Path, name: str) -> tuple[FMU2Slave, dict[str, int]]:
    md = read_model_description(str(path))
    slave = FMU2Slave(
        guid=md.guid,
        unzipDirectory=extract(str(path)),
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName=name,
    )
    slave.instantiate()
    return slave, {v.name: v.valueReference for v in md.modelVariables}


@dataclass
class Flight:
    x: np.ndarray  # (n, 12) the plant's state at step k (STATE order)
    rotors: np.ndarray  # (n, 4) the commands the plant flew from step k [N]
    out: dict[str, np.ndarray]  # controller outputs at step k (RECORDED and FLAGS)


def fly_fmpy(
    plant_fmu: Path,
    controller_fmu: Path,
    n: int,
    dt: float,
    delayed: bool,
    params: dict[str, float] | None = None,
    anti_windup: bool = False,
) -> Flight:
    """Fly paper-fault with the two FMUs in one exchange loop. delayed=False orders the exchange
    (plant outputs -> controller inputs -> controller outputs -> plant inputs -> both doStep);
    delayed=True exchanges after both stepped, as a Jacobi master (libcosim) does. `params`: Real
    parameters of the controller FMU to set."""
    plant, pv = open_slave(plant_fmu, "plant")
    ctrl, cv = open_slave(controller_fmu, "controller")
    try:
        for s in (plant, ctrl):
            s.setupExperiment(startTime=0.0)
        plant.setReal([pv[k] for k in START], list(START.values()))
        ctrl.setBoolean([cv["reference_spiral"], cv["anti_windup"]], [True, anti_windup])
        if params:
            ctrl.setReal([cv[k] for k in params], list(params.values()))
        for s in (plant, ctrl):
            s.enterInitializationMode()
        for s in (plant, ctrl):
            s.exitInitializationMode()
        x_p, x_c = [pv[k] for k in STATE], [cv[k] for k in STATE]
        r_c, r_p = [cv[k] for k in ROTORS], [pv[k] for k in ROTORS]
        rec, flags = [cv[k] for k in RECORDED], [cv[k] for k in FLAGS]
        k_fault = int(round(PAPER_FAULT_S / dt))
        xs, rs, outs = [], [], []
        x = plant.getReal(x_p)
        ctrl.setReal(x_c, x)  # the initial exchange (a Jacobi master makes it in initialization too)
        rot = ctrl.getReal(r_c)
        for k in range(n):
            if k == k_fault:
                plant.setReal([pv[f] for f in FAULT], list(FAULT.values()))
            if not delayed:
                ctrl.setReal(x_c, x)
                rot = ctrl.getReal(r_c)
            xs.append(x)
            rs.append(rot)
            outs.append(ctrl.getReal(rec) + [float(b) for b in ctrl.getBoolean(flags)])
            plant.setReal(r_p, rot)
            if delayed:
                ctrl.setReal(x_c, x)
            plant.doStep(k * dt, dt)
            ctrl.doStep(k * dt, dt)
            x = plant.getReal(x_p)
            if delayed:
                rot = ctrl.getReal(r_c)
        columns = np.array(outs)
        return Flight(np.array(xs), np.array(rs), {name: columns[:, i] for i, name in enumerate(RECORDED + FLAGS)})
    finally:
        for s in (plant, ctrl):
            s.terminate()
            s.freeInstance()
