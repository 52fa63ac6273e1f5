"""The controller FMU (C generated from the controller's CasADi functions) flown with the plant FMU
by fmpy, in an exchange loop ordered as the zero-delay loop of quadftc's own engine: it flies
paper-fault as `quadftc run --scenario paper-fault` does, to far below a millimetre."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu
from tests.fmu_controller.conftest import STATE, fly_fmpy, open_slave

from quadftc.control.config import ControllerConfig
from quadftc.engine.inprocess import fly
from quadftc.plant.interface import MappingError
from quadftc.plant.mapping import Mapping
from quadftc.sim.binding import constraint_limits
from quadftc.sim.metrics import compute_metrics
from quadftc.sim.presets import PAPER_FAULT_S, preset

# compared metrics: errors [m], counts, fractions
METRICS = (
    "rmse_m",
    "rmse_pre_fault_m",
    "rmse_post_fault_m",
    "max_err_m",
    "max_err_post_fault_m",
    "final_err_m",
    "mean_err_last_5s_m",
    "recovery_time_s",
    "mpc_solves",
    "mpc_fallbacks",
    "mpc_relaxed",
    "thrust_on_bound_frac",
    "torque_on_bound_frac",
)


def flight_metrics(flight, run_tel, cfg: ControllerConfig) -> dict:
    """quadftc.sim.metrics on the FMU flight's rows, with the reference the run's telemetry has."""
    outer = flight.out["outer_updated"] == 1.0
    t = run_tel.col("t")
    return compute_metrics(
        t=t,
        p=flight.x[:, 0:3],
        pd=run_tel.vec("pd"),
        uT=flight.out["u_T"],
        u_tau=np.stack([flight.out[f"u_tau_{a}"] for a in "xyz"], axis=1),
        q=flight.x[:, 6:9],
        solve_ms=flight.out["mpc_solve_ms"][outer],
        fallbacks=flight.out["mpc_fallback"][outer],
        relaxed=flight.out["mpc_relaxed"][outer],
        limits=constraint_limits(cfg),
        t_fault=PAPER_FAULT_S,
        solve_t=t[outer],
        outer_uT=flight.out["u_T"][outer],
    )


def test_the_plant_declares_no_feedthrough_on_its_state_and_the_controller_feedthrough(quadrotor_fmu, controller_fmu):
    """What an ordering master reads to sort the exchange: the plant's state outputs depend on no
    input (so plant -> controller -> plant is no algebraic loop), the controller's commands on its
    inputs (every input: no dependencies attribute)."""
    plant = {u.variable.name: u.dependencies for u in read_model_description(str(quadrotor_fmu)).outputs}
    assert all(plant[name] == [] for name in STATE)
    assert plant["thrust"] is None  # the applied thrust follows the commands set at the same instant
    ctrl = {u.variable.name: u.dependencies for u in read_model_description(str(controller_fmu)).outputs}
    assert all(ctrl[name] is None for name in ("T1", "T2", "T3", "T4"))


def test_controller_fmu_validates_and_declares_its_interface(controller_fmu):
    assert validate_fmu(str(controller_fmu)) == []
    md = read_model_description(str(controller_fmu))
    var = {v.name: v for v in md.modelVariables}
    assert md.coSimulation.modelIdentifier == "QuadftcController"
    assert float(md.defaultExperiment.stepSize) == ControllerConfig.paper().dt
    for name in ("p_x", "v_z", "phi", "omega_y", "pd_x", "pd_dot_y", "pd_ddot_z"):
        assert var[name].causality == "input"
    # what the MPC's NLP is generated for is built in: read back, never set
    for name in ("N", "Np", "Delta", "m", "g", "l", "lambda_p", "Q_z", "RT"):
        assert var[name].causality == "calculatedParameter"
        assert var[name].start is None
    # the rest of the configuration is parameters, the paper's values by default
    cfg = ControllerConfig.paper()
    for name, value in (("c_p", cfg.gains.c_p), ("q_bar", cfg.bounds.q_bar), ("Ixx", cfg.params.Ixx)):
        assert var[name].causality == "parameter" and float(var[name].start) == value
    slave, vr = open_slave(controller_fmu, "config")
    try:
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        assert slave.getInteger([vr["N"], vr["Np"]]) == [cfg.N, cfg.mpc.Np]
        got = slave.getReal([vr["Delta"], vr["m"], vr["lambda_p"]])
        assert got == [cfg.dt, cfg.params.m, cfg.gains.lambda_p]  # the same doubles
        with pytest.raises(FMICallException):  # a built-in value refuses to be set
            slave.setReal([vr["lambda_p"]], [3.0])
        slave.setReal([vr["eps"]], [0.0])  # a parameter takes it, the start refuses it (as ControllerConfig)
        with pytest.raises(FMICallException):
            slave.exitInitializationMode()
    finally:
        slave.freeInstance()
    assert var["reference_spiral"].causality == "parameter"
    outputs = {u.variable.name for u in md.outputs}
    assert {"T1", "T2", "T3", "T4", "u_T", "mpc_iterations", "mpc_fallback", "mpc_solve_ms"} <= outputs


# One broken value per rule table of quadftc.control.config (positive, non-negative, (0, 1], the
# tightening below its bound) and of Table 1 (positive, as a vehicle's mapping is checked), and
# the unchanged defaults: the FMU's start refuses what Python refuses, its C checks being
# generated from the same tables.
RULE_CASES = [("c_p", -1.0), ("Ixx", 0.0), ("kappa_q", -0.1), ("eps", 1.5), ("sigma_T0_bar", 2.0), (None, None)]


def test_the_fmu_refuses_what_controller_config_refuses(controller_fmu):
    cfg = ControllerConfig.paper()
    for name, value in RULE_CASES:
        slave, vr = open_slave(controller_fmu, f"rule-{name}")
        try:
            slave.setupExperiment(startTime=0.0)
            slave.enterInitializationMode()
            if name is None:
                slave.exitInitializationMode()  # the defaults are valid
                continue
            slave.setReal([vr[name]], [value])
            with pytest.raises(FMICallException):
                slave.exitInitializationMode()
        finally:
            slave.freeInstance()
        if name == "Ixx":
            with pytest.raises(MappingError):
                Mapping.from_dict({"parameters": {name: value}})
            continue
        part = cfg.gains if hasattr(cfg.gains, name) else cfg.bounds
        with pytest.raises(ValueError):
            type(part)(**{**vars(part), name: value})


def test_fmpy_zero_delay_flight_equals_quadftc_run(quadrotor_fmu, controller_fmu, run):
    cfg = run.spec.controller_config
    n = len(run.telemetry.col("t"))
    flight = fly_fmpy(quadrotor_fmu, controller_fmu, n, cfg.dt, delayed=False)
    tel = run.telemetry
    # the same maths (generated C against numpy, the same compiled SQP) and the same loop: the
    # two flights differ by rounding only, amplified by the closed loop over 1500 steps; 1e-6 m
    # is far below anything a metric resolves
    np.testing.assert_allclose(flight.x[:, 0:3], tel.vec("p"), rtol=0, atol=1e-6)
    np.testing.assert_allclose(flight.x[:, 6:9], tel.vec("q"), rtol=0, atol=1e-6)
    np.testing.assert_allclose(flight.rotors, tel.vec("rotor", 4), rtol=0, atol=1e-6)
    np.testing.assert_allclose(flight.out["sigma_p_hat"], tel.col("sigma_p_hat"), rtol=0, atol=1e-6)
    np.testing.assert_array_equal(flight.out["outer_updated"], tel.col("outer"))
    np.testing.assert_array_equal(flight.out["mpc_fallback"], tel.col("mpc_fallback"))
    ours = flight_metrics(flight, tel, cfg)
    for key in METRICS:
        want = run.metrics[key]
        assert ours[key] == pytest.approx(want, abs=1e-6), key
    assert run.metrics["rmse_post_fault_m"] > 2 * run.metrics["rmse_pre_fault_m"]  # the fault was flown


def test_fmpy_flight_with_the_tuned_parameters_equals_quadftc_run_tuned(quadrotor_fmu, controller_fmu):
    """The paper's build, given the tuned profile's gains and anti-windup as parameters, flies
    `quadftc run --scenario paper-fault-tuned` (the tuned profile keeps the MPC's NLP)."""
    run = fly(preset("paper-fault-tuned"))
    cfg = run.spec.controller_config
    assert cfg == ControllerConfig.tuned()
    params = {"lambda_q": cfg.gains.lambda_q, "kappa_p0": cfg.gains.kappa_p0, "kappa_q0": cfg.gains.kappa_q0}
    n = len(run.telemetry.col("t"))
    flight = fly_fmpy(quadrotor_fmu, controller_fmu, n, cfg.dt, delayed=False, params=params, anti_windup=True)
    # rounding only, as in the paper flight, but not as small: the rotor commands agree to 1e-14 N
    # until the SQP of the outer step at 13 s returns a point 3e-9 away (both converged to its
    # 1e-9 tolerance from inputs a few ulps apart), and the tuned profile's stiffer loop grows that
    # to 6e-6 m by the end of the flight; 1e-4 m bounds it with room, far below what the metrics resolve
    np.testing.assert_allclose(flight.x[:, 0:3], run.telemetry.vec("p"), rtol=0, atol=1e-4)
    np.testing.assert_allclose(flight.rotors, run.telemetry.vec("rotor", 4), rtol=0, atol=1e-2)
    ours = flight_metrics(flight, run.telemetry, cfg)
    for key in ("rmse_m", "max_err_m", "rmse_post_fault_m", "mpc_fallbacks"):
        assert ours[key] == pytest.approx(run.metrics[key], abs=1e-5), key
    # and the parameters did change the flight: the paper's gains fly it otherwise
    paper = fly_fmpy(quadrotor_fmu, controller_fmu, n, cfg.dt, delayed=False)
    assert np.abs(paper.x[:, 0:3] - flight.x[:, 0:3]).max() > 1e-2


def test_cli_build_controller_prints_the_path_last(controller_fmu, tmp_path):
    """`quadftc fmu build-controller --out DIR` copies the build (cached: the session's) there."""
    res = subprocess.run(
        [sys.executable, "-m", "quadftc.cli", "fmu", "build-controller", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert res.returncode == 0, res.stderr
    out = Path(res.stdout.strip().splitlines()[-1])
    assert out == (tmp_path / "QuadftcController.fmu").resolve()
    assert out.read_bytes() == controller_fmu.read_bytes()  # the same sources, the same cached build
