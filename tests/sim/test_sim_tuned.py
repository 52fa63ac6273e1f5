"""The tuned profile (ControllerConfig.tuned: the paper's laws and constraints, other gains, the
anti-windup CHOICE on) and the gain overrides of a spec, flown on the real FMU."""

from __future__ import annotations

import pytest
from tests.sim.cli_run import run_metrics

from quadftc.control.config import ControllerConfig
from quadftc.control.stability import check_config
from quadftc.engine.inprocess import fly
from quadftc.sim.core import RunStatus
from quadftc.sim.presets import preset


def test_the_profile_selects_the_configuration():
    assert preset("paper-fault").controller_config == ControllerConfig.paper()
    assert preset("paper-fault-tuned").controller_config == ControllerConfig.tuned()
    spec = preset("paper-fault").with_overrides(controller={"profile": "tuned", "anti_windup": False})
    assert spec.controller_config == ControllerConfig.tuned().with_(anti_windup=False)  # an override still wins


def test_gain_overrides_replace_only_the_given_fields():
    spec = preset("paper-fault-tuned").with_overrides(
        controller={"gains": {"kappa_p0": 2.0, "Q": [1, 2, 3], "N": 4, "inner_adapt_literal": False}}
    )
    cfg, tuned = spec.controller_config, ControllerConfig.tuned()
    assert cfg.gains.kappa_p0 == 2.0 and cfg.gains.lambda_q == tuned.gains.lambda_q
    assert cfg.mpc.Q == (1.0, 2.0, 3.0) and cfg.mpc.Rq == tuned.mpc.Rq
    assert cfg.N == 4 and cfg.inner_adapt_literal is False and cfg.anti_windup is True


@pytest.mark.parametrize(
    "gains, what",
    [({"kappa_p0": -1}, "greater than or equal to 0"), ({"eps": 1.5}, "less than or equal to 1"), ({"Q": [1, 2]}, "3")],
)
def test_bad_gain_overrides_are_refused_with_a_reason(gains, what):
    with pytest.raises(ValueError, match=what):
        preset("paper-fault").with_overrides(controller={"gains": gains})


def test_the_tuned_profile_flies_the_papers_compiled_solver():
    from quadftc.control.mpc.build import build_key

    # only the loops' gains differ: the NLP (lambda_p, N Delta, Np, Q, R) is the paper's, so no
    # second solver is compiled (a compile takes minutes)
    assert build_key(ControllerConfig.tuned()) == build_key(ControllerConfig.paper())


def test_c1_and_c2_still_hold_for_the_tuned_profile():
    r = check_config(ControllerConfig.tuned())
    assert r.c1 and r.c2  # alpha scaled by 1/lambda_q; the other constants Section 6.1's
    assert r.c2_rhs == pytest.approx(3.8277, abs=1e-4)  # measured 3.8277 against LHS 3.1554


@pytest.fixture(scope="module")
def tuned_runs(quadrotor_fmu):
    names = ("paper-fault-tuned", "paper-nominal-tuned")
    runs = {n: fly(preset(n), fmu_path=quadrotor_fmu) for n in names}
    for n in ("gust", "mass-drop"):
        runs[n] = fly(preset(n).with_overrides(controller={"profile": "tuned"}), fmu_path=quadrotor_fmu)
    return runs


def _clean(m):
    assert m["mpc_fallbacks"] == 0 and m["constraints_violated"] == []


def test_the_tuned_profile_never_leaves_3_cm_after_the_fault(tuned_runs):
    r = tuned_runs["paper-fault-tuned"]
    assert r.status is RunStatus.finished
    m = r.metrics
    # targets: peak <= 0.03 m after the fault (measured 0.0103 m), RMSE <= 8 mm (measured 2.08 mm)
    assert m["max_err_post_fault_m"] <= 0.03
    assert m["recovery_time_s"] == 0.0  # never outside the 5 cm band
    assert m["rmse_m"] <= 0.008
    _clean(m)


def test_the_tuned_profile_tracks_the_fault_free_spiral_below_1_mm(tuned_runs):
    m = tuned_runs["paper-nominal-tuned"].metrics
    assert m["rmse_m"] <= 0.001  # target 1.0 mm; measured 0.43 mm
    _clean(m)


def test_the_tuned_profile_meets_the_gust_and_mass_drop_targets(tuned_runs):
    gust, mass = tuned_runs["gust"].metrics, tuned_runs["mass-drop"].metrics
    assert gust["max_err_post_fault_m"] <= 0.03  # target; measured 0.0159 m
    assert mass["rmse_m"] <= 0.002  # target; measured 1.28 mm
    _clean(gust)
    _clean(mass)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["far-start", "waypoints"])
def test_the_tuned_profile_is_no_worse_than_the_paper_off_the_spiral(name, quadrotor_fmu):
    paper = fly(preset(name), fmu_path=quadrotor_fmu).metrics
    tuned = fly(preset(name).with_overrides(controller={"profile": "tuned"}), fmu_path=quadrotor_fmu).metrics
    # measured: far start RMSE 1.517 against 1.625 m, peak 5.55 against 5.61 m; waypoints RMSE
    # 0.193 against 0.250 m, peak 0.60 against 0.64 m (and no attitude violation, the paper's has one)
    assert tuned["rmse_m"] <= paper["rmse_m"] and tuned["max_err_m"] <= paper["max_err_m"]
    assert tuned["mpc_fallbacks"] <= paper["mpc_fallbacks"]
    assert set(tuned["constraints_violated"]) <= set(paper["constraints_violated"])


def test_quadftc_run_profile_tuned(tmp_path, quadrotor_fmu):
    m = run_metrics(quadrotor_fmu, tmp_path / "m.json", "--scenario", "paper-fault", "--profile", "tuned")
    # the same flight as the paper-fault-tuned preset: peak 0.0103 m, RMSE 2.08 mm
    assert m["max_err_post_fault_m"] <= 0.03 and m["recovery_time_s"] == 0.0 and m["rmse_m"] <= 0.008
