"""The cascaded PID baseline (quadftc.control.pid): its loops' algebra, and the paper scenarios
flown with it on the real FMU, in-process and through `quadftc run --controller pid`."""

from __future__ import annotations

import numpy as np
import pytest
from tests.sim.cli_run import run_metrics

from quadftc.cli.run import CONTROLLER_CHOICES
from quadftc.control.config import CONTROLLER_KINDS, ControllerConfig
from quadftc.control.pid import AttitudePID, CascadedPID, PositionPID
from quadftc.control.reference import Hover
from quadftc.engine.inprocess import fly
from quadftc.sim.binding import build_controller
from quadftc.sim.core import RunStatus
from quadftc.sim.presets import preset

CFG = ControllerConfig.paper().with_(kind="pid")
MG = CFG.params.hover_thrust


def test_the_cli_offers_every_controller_kind():
    assert CONTROLLER_CHOICES == CONTROLLER_KINDS


def test_an_unknown_kind_is_refused():
    with pytest.raises(ValueError, match="kind must be one of lmpc, pid"):
        ControllerConfig.paper().with_(kind="lqr")


def test_the_spec_selects_the_pid():
    spec = preset("paper-fault").with_overrides(controller={"kind": "pid"})
    assert spec.controller_config.kind == "pid"
    assert isinstance(build_controller(spec.controller_config, Hover()), CascadedPID)
    assert preset("paper-fault").controller_config.kind == "lmpc"  # the default stays the paper's


def test_on_the_reference_at_rest_the_position_loop_commands_hover():
    loop = PositionPID(CFG, Hover(p=(0.0, 0.0, 1.0)))
    s = loop.step(0, [0.0, 0.0, 1.0], [0.0, 0.0, 0.0])
    assert s.u_T == pytest.approx(MG, rel=1e-12)  # m g exactly, up to round-off
    np.testing.assert_allclose(s.q_r, 0.0, atol=1e-12)
    assert s.stats.solver == "none"  # no MPC ran


def test_the_velocity_integrator_stops_while_the_thrust_saturates():
    loop = PositionPID(CFG, Hover(p=(0.0, 0.0, 1.0)))
    s = loop.step(0, [0.0, 0.0, -9.0], [0.0, 0.0, 0.0])  # 10 m below: asks far more than T_bar
    assert s.u_T == pytest.approx(MG + CFG.bounds.uT_halfwidth, abs=1e-12)  # clamped onto Omega_T (6a)
    np.testing.assert_array_equal(loop.state.integral, 0.0)
    loop.step(CFG.N, [0.0, 0.0, 0.99], [0.0, 0.0, 0.0])  # 1 cm below: unsaturated, integrates
    assert loop.state.integral[2] < 0.0  # the integral term raises the acceleration command (a = ... - I)


def test_the_tilt_stays_inside_the_attitude_set():
    loop = PositionPID(CFG, Hover(p=(0.0, 0.0, 1.0)))
    s = loop.step(0, [5.0, 0.0, 1.0], [0.0, 0.0, 0.0])  # 5 m aside: the raw tilt is far beyond q_bar
    assert np.linalg.norm(s.q_r) == pytest.approx(CFG.bounds.q_bar, rel=1e-12)


def test_the_torque_is_saturated_radially_onto_omega_tau():
    outer = PositionPID(CFG, Hover()).step(0, [0.0, 0.0, 1.0], [0.0, 0.0, 0.0])
    loop = AttitudePID(CFG)
    s = loop.step(0, [0.0, 0.0, 0.0], [30.0, -20.0, 5.0], outer)  # spinning fast: a huge rate error
    assert s.saturated
    assert np.linalg.norm(s.u_tau) == pytest.approx(CFG.bounds.tau_max, rel=1e-12)
    np.testing.assert_allclose(s.u_tau / np.linalg.norm(s.u_tau), s.u_tau_raw / np.linalg.norm(s.u_tau_raw))
    np.testing.assert_array_equal(loop.state.integral, 0.0)  # held while saturated


def test_the_loops_refuse_steps_out_of_order():
    c = CascadedPID(CFG, Hover())
    c.step(0, [0, 0, 1], [0, 0, 0], [0, 0, 0], [0, 0, 0])
    with pytest.raises(ValueError, match="does not follow"):
        c.step(0, [0, 0, 1], [0, 0, 0], [0, 0, 0], [0, 0, 0])
    with pytest.raises(ValueError, match="first step must be an outer step"):
        CascadedPID(CFG, Hover()).step(1, [0, 0, 1], [0, 0, 0], [0, 0, 0], [0, 0, 0])


@pytest.fixture(scope="module")
def pid_runs(quadrotor_fmu):
    names = ("paper-nominal", "gust", "far-start")
    return {n: fly(preset(n).with_overrides(controller={"kind": "pid"}), fmu_path=quadrotor_fmu) for n in names}


def test_the_pid_tracks_the_fault_free_spiral(pid_runs):
    r = pid_runs["paper-nominal"]
    assert r.status is RunStatus.finished
    # measured 1.2 mm on this FMU; 1.5 mm: room for round-off differences between builds
    assert r.metrics["rmse_m"] <= 0.0015
    assert r.metrics["mpc_solves"] == 0  # no MPC: the solve statistics say so
    assert r.metrics["constraints_violated"] == []


def test_the_pid_rides_out_the_gust_and_the_far_start(pid_runs):
    gust = pid_runs["gust"].metrics
    # measured peak 0.050 m after the gust's start; 0.06 m: room for plant differences
    assert gust["max_err_post_fault_m"] <= 0.06
    far = pid_runs["far-start"]
    assert far.status is RunStatus.finished
    # it converges (measured 2 cm at the end from 5.5 m away) and never leaves its sets
    assert far.metrics["final_err_m"] <= 0.05
    assert far.metrics["constraints_violated"] == []


def test_quadftc_run_flies_the_paper_fault_with_the_pid(tmp_path, quadrotor_fmu):
    m = run_metrics(quadrotor_fmu, tmp_path / "m.json", "--scenario", "paper-fault", "--controller", "pid")
    assert m["status"] == "finished" and m["sim_time_s"] == pytest.approx(29.98)  # the whole 30 s
    # measured: peak 0.0248 m after the fault, RMSE 4.9 mm; the bounds leave room for round-off
    assert m["max_err_post_fault_m"] <= 0.03
    assert m["rmse_m"] <= 0.006
    assert m["mpc_solves"] == 0 and m["constraints_violated"] == []


@pytest.mark.slow
def test_the_pid_over_zenoh_flies_the_in_process_flight_exactly(quadrotor_fmu):
    from quadftc.engine.zenoh import ZenohOptions, ZenohRun
    from quadftc.sim.telemetry import INDEX

    # its loops travel the bus as the MPC's do (the same sample types): 16 s covers the fault
    spec = preset("paper-fault").with_overrides(controller={"kind": "pid"}, duration_s=16.0)
    reference = fly(spec, fmu_path=quadrotor_fmu)
    run = ZenohRun(spec, fmu_path=quadrotor_fmu, options=ZenohOptions(outer_participant=True)).run()
    assert run.status is RunStatus.finished, run.error
    keep = [i for i in range(reference.telemetry.data.shape[1]) if i != INDEX["mpc_solve_ms"]]
    np.testing.assert_array_equal(run.telemetry.data[:, keep], reference.telemetry.data[:, keep])
