"""One telemetry row (quadftc/sim/telemetry.py COLUMNS) from a plant sample and a control step.

Shared by every transport so that the in-process and the Zenoh runs write identical tables.
The true values of the estimated parameters follow their definitions in the paper:
sigma_p = m / sigma_T, sigma_p0 = (r(q) sigma_T0 + wind) / m  (11; wind enters like sigma_T0),
sigma_q = I / sigma_tau, sigma_q0 = sigma_tau0 / I  (23), with I scaled with the current mass.
"""

from __future__ import annotations

import math

import numpy as np

from quadftc.control.config import ControllerConfig
from quadftc.control.controller import ControlStep
from quadftc.control.geometry import thrust_direction
from quadftc.control.reference import Reference
from quadftc.plant.interface import Faults, PlantState
from quadftc.sim.telemetry import COLUMNS, INDEX, span

_N = len(COLUMNS)
_S = {
    name: span(name)
    for name in (
        "p",
        "pd",
        "v",
        "vd",
        "q",
        "qr",
        "omega",
        "u_tau",
        "torque",
        "sigma_p0_hat",
        "sigma_p0_true",
        "sigma_q_hat",
        "sigma_q_true",
        "sigma_q0_hat",
        "sigma_q0_true",
    )
}
_ROTOR = span("rotor", 4)


def telemetry_row(
    k: int,
    dt: float,
    state: PlantState,
    ctrl: ControlStep,
    reference: Reference,
    faults: Faults,
    cfg: ControllerConfig,
) -> np.ndarray:
    """The row of step k: the plant's state, the controller's step `ctrl` and its configuration."""
    t = k * dt
    pd, vd, _ = reference.eval(t)
    row = np.empty(_N)
    row[INDEX["k"]], row[INDEX["t"]] = k, t
    row[_S["p"]], row[_S["pd"]], row[_S["v"]], row[_S["vd"]] = state.p, pd, state.v, vd
    row[_S["q"]], row[_S["qr"]], row[_S["omega"]] = state.q, ctrl.q_r, state.omega
    row[INDEX["err"]] = math.sqrt(float(np.dot(state.p - pd, state.p - pd)))
    row[INDEX["uT"]], row[_S["u_tau"]], row[_ROTOR] = ctrl.u_T, ctrl.u_tau, ctrl.rotors
    row[INDEX["thrust"]], row[_S["torque"]] = state.thrust, state.torque

    mass = state.mass if math.isfinite(state.mass) else cfg.params.m
    inertia = cfg.params.inertia * (mass / cfg.params.m)
    row[INDEX["mass"]] = mass
    row[INDEX["sigma_p_hat"]], row[_S["sigma_p0_hat"]] = ctrl.sigma_p, ctrl.sigma_p0
    row[INDEX["sigma_p_true"]] = mass / state.sigma_T
    row[_S["sigma_p0_true"]] = (thrust_direction(state.q) * state.sigma_T0 + faults.wind) / mass
    row[_S["sigma_q_hat"]], row[_S["sigma_q0_hat"]] = ctrl.sigma_q, ctrl.sigma_q0
    row[_S["sigma_q_true"]] = inertia / state.sigma_tau
    row[_S["sigma_q0_true"]] = state.sigma_tau0 / inertia

    mpc = ctrl.mpc
    row[INDEX["outer"]] = 1.0 if ctrl.outer_updated else 0.0
    row[INDEX["mpc_success"]] = float(mpc.success)
    row[INDEX["mpc_iterations"]] = mpc.iterations
    row[INDEX["mpc_solve_ms"]] = mpc.solve_ms
    row[INDEX["mpc_fallback"]] = float(mpc.fallback)
    row[INDEX["mpc_relaxed"]] = float(mpc.relaxed)
    row[INDEX["mpc_cost"]] = mpc.cost
    return row
