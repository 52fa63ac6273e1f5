"""The controller FMU (C generated from the controller's CasADi functions) flown with the plant FMU
by fmpy, in an exchange loop ordered as the zero-delay loop of quadftc's own engine: it flies
paper-fault as `quadftc run --scenario paper-fault` does, to far below a millimetre."""

from __future__ import annotations

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu
from tests.fmu_controller.conftest import fly_fmpy, open_slave

from quadftc.control.config import ControllerConfig
from quadftc.sim.binding import constraint_limits
from quadftc.sim.metrics import compute_metrics
from quadftc.sim.presets import PAPER_FAULT_S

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


def test_controller_fmu_validates_and_declares_its_interface(controller_fmu):
    assert validate_fmu(str(controller_fmu)) == []
    md = read_model_description(str(controller_fmu))
    var = {v.name: v for v in md.modelVariables}
    assert md.coSimulation.modelIdentifier == "QuadftcController"
    assert float(md.defaultExperiment.stepSize) == ControllerConfig.paper().dt
    for name in ("p_x", "v_z", "phi", "omega_y", "pd_x", "pd_dot_y", "pd_ddot_z"):
        assert var[name].causality == "input"
    # the configuration is reported as built in: read back, not set
    for name in ("N", "Np", "Delta", "c_p", "m", "q_bar"):
        assert var[name].causality == "calculatedParameter"
        assert var[name].start is None
    cfg = ControllerConfig.paper()
    slave, vr = open_slave(controller_fmu, "config")
    try:
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        assert slave.getInteger([vr["N"], vr["Np"]]) == [cfg.N, cfg.mpc.Np]
        got = slave.getReal([vr["Delta"], vr["c_p"], vr["m"], vr["q_bar"]])
        assert got == [cfg.dt, cfg.gains.c_p, cfg.params.m, cfg.bounds.q_bar]  # the same doubles
        with pytest.raises(FMICallException):  # a built-in value refuses to be set
            slave.setReal([vr["c_p"]], [3.0])
    finally:
        slave.freeInstance()
    assert var["reference_spiral"].causality == "parameter"
    # the rotor commands are outputs that depend on the inputs (direct feedthrough)
    outputs = {u.variable.name: u for u in md.outputs}
    assert {"T1", "T2", "T3", "T4", "u_T", "mpc_iterations", "mpc_fallback", "mpc_solve_ms"} <= set(outputs)
    assert outputs["T1"].dependencies is None or var["p_x"] in outputs["T1"].dependencies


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
