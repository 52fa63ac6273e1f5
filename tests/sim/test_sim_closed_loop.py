"""The paper's closed-loop figures on the real FMU through fmpy, in-process driver."""

from __future__ import annotations

import numpy as np
import pytest

from quadftc.engine.inprocess import fly
from quadftc.params import QuadrotorParams
from quadftc.plant.interface import InitialState
from quadftc.plant.runner import FmuPlant
from quadftc.sim.core import RunStatus
from quadftc.sim.presets import preset
from quadftc.sim.scenario import InitialSpec, ReferenceSpec, ScenarioSpec
from quadftc.sim.telemetry import INDEX


@pytest.fixture(scope="module")
def runs(quadrotor_fmu):
    names = ("paper-nominal", "paper-fault", "paper-fault-noadapt")
    return {n: fly(preset(n), fmu_path=quadrotor_fmu) for n in names}


def test_fault_free_tracks_the_spiral_within_5_mm(runs):
    m = runs["paper-nominal"].metrics
    assert runs["paper-nominal"].status is RunStatus.finished
    assert m["rmse_m"] <= 0.005  # fault-free RMSE <= 5 mm (docs/paper-notes.md: 2-3 mm; room for plant differences)
    assert m["mpc_solves"] == 300  # 30 s / 0.1 s, scheduled by k % N
    assert m["mpc_fallbacks"] == 0
    assert m["constraints_violated"] == []


def test_paper_fault_with_adaptation_peaks_below_15_cm_and_decays(runs):
    m = runs["paper-fault"].metrics
    assert m["rmse_pre_fault_m"] <= 0.005  # same flight as fault-free until 15 s
    assert m["max_err_post_fault_m"] <= 0.15  # docs/paper-notes.md: about 0.1 m; 0.15 m: room for plant differences
    # decaying: the last 5 s average well under the peak (0.5: clearly decaying, not just wobbling)
    assert m["mean_err_last_5s_m"] <= 0.5 * m["max_err_post_fault_m"]
    assert m["mpc_fallbacks"] == 0
    assert m["constraints_violated"] == []


def test_without_adaptation_the_error_does_not_recover(runs):
    adapt, plain = runs["paper-fault"].metrics, runs["paper-fault-noadapt"].metrics
    assert plain["recovery_time_s"] is None  # never back within 5 cm
    assert plain["mean_err_last_5s_m"] >= 0.15  # docs/paper-notes.md: settles near 0.19 m
    assert plain["mean_err_last_5s_m"] >= 3 * adapt["mean_err_last_5s_m"]  # "clearly worse"
    assert plain["mpc_fallbacks"] == 0
    assert plain["constraints_violated"] == []


def test_estimates_move_toward_the_true_fault_parameters(runs):
    tel = runs["paper-fault"].telemetry
    before = tel.data[int(14.9 / 0.02)]
    after = tel.data[-1]
    true_after = after[INDEX["sigma_p_true"]]
    # sigma_p = m / sigma_T rises from m to m / 0.9 after the fault; the estimate must follow it
    assert before[INDEX["sigma_p_true"]] == pytest.approx(2.618, rel=1e-12)
    assert true_after == pytest.approx(2.618 / 0.9, rel=1e-9)
    assert abs(after[INDEX["sigma_p_hat"]] - true_after) < abs(before[INDEX["sigma_p_hat"]] - true_after)
    # sigma_q0 = I^-1 tau0 absorbs the bias torques [l, l, 0] of rotors 1 and 4: it starts from 0
    # and must grow toward its true value with the right sign (slowly: the literal eps^2 kappa law)
    for axis in ("x", "y"):
        assert 0 < after[INDEX[f"sigma_q0_hat_{axis}"]] < after[INDEX[f"sigma_q0_true_{axis}"]]


def test_two_runs_give_identical_telemetry(quadrotor_fmu, runs):
    again = fly(preset("paper-fault"), fmu_path=quadrotor_fmu)
    first = runs["paper-fault"].telemetry.data
    solve = INDEX["mpc_solve_ms"]  # wall time of each solve: measured, never used for control
    keep = [i for i in range(first.shape[1]) if i != solve]
    assert np.array_equal(first[:, keep], again.telemetry.data[:, keep], equal_nan=True)


def test_a_failing_plant_step_ends_the_run_failed_with_its_data_kept(rigidbody_fmu, rigidbody_mapping):
    spec = ScenarioSpec(
        name="hover-fail",
        duration_s=3.0,
        reference=ReferenceSpec(kind="hover", center=[0.0, 0.0, 1.0]),
        initial=InitialSpec(p=[0.0, 0.0, 1.0], v=[0.0, 0.0, 0.0]),
    )
    # the test FMU's own defaults differ from Table 1: fly it with the controller's parameters
    plant = FmuPlant(
        rigidbody_fmu,
        mapping=rigidbody_mapping,
        dt=0.02,
        params=QuadrotorParams(),
        initial=InitialState(p=np.array([0.0, 0.0, 1.0])),
        fmu_parameters={"fail_time": 1.0},
    )
    result = fly(spec, plant=plant)
    assert result.status is RunStatus.failed
    assert "fmi2DoStep" in result.error
    assert 45 <= result.telemetry.n <= 51  # the steps up to 1.0 s are kept
    assert result.metrics["rmse_m"] < 1e-6  # and they were a good hover
    assert result.events[-1]["kind"] == "run_failed"
