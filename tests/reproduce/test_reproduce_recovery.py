"""The recovery studies' specs and analyses (quadftc.reproduce.recovery, .identifiability): pure,
no flights. The quick reproduction (test_reproduce_quick) flies them and checks the report."""

from __future__ import annotations

import numpy as np
import pytest

from quadftc.control.config import ControllerConfig
from quadftc.control.mpc.build import build_key
from quadftc.reproduce import recovery as rc
from quadftc.reproduce.identifiability import excitation, final_errors, mismatch
from quadftc.reproduce.studies import figure_runs
from quadftc.sim.telemetry import COLUMNS, INDEX, span


@pytest.mark.parametrize("quick", [True, False])
def test_every_comparison_cell_is_flown_exactly_once(quick):
    figure = {r.name for r in figure_runs(quick)}
    own = [r.name for r in rc.recovery_runs(quick)]
    assert len(own) == len(set(own)) and not figure & set(own)  # unique, and no flight twice
    flown = figure | set(own)
    for c in rc.CONTROLLERS:
        for study in rc.comparison_studies(quick):
            assert rc.comparison_name(c, study) in flown, (c, study)
        for axis, m in rc.envelope_points(quick):
            assert rc.envelope_cmp_name(c, axis, m) in flown
    for v in rc.AW_VARIANTS:
        for study in rc.aw_studies(quick):
            assert rc.aw_name(v, study) in flown, (v, study)


def test_each_comparison_run_flies_its_controller():
    runs = {r.name: r.spec.controller_config for r in rc.recovery_runs(True)}
    assert runs["cmp/pid/paper-fault"].kind == "pid"
    assert runs["cmp/tuned/paper-fault"] == ControllerConfig.tuned()
    assert runs["cmp/no-adaptation/paper-nominal"].adapt is False
    assert runs["aw/tuned-aw-off/paper-fault"] == ControllerConfig.tuned().with_(anti_windup=False)


def test_each_variation_changes_one_thing_and_is_interpreted_exactly_when_it_changes_the_nlp():
    paper = ControllerConfig.paper()
    for run, v in zip(rc.sensitivity_runs(), rc.sensitivity_variations()):
        cfg = run.spec.controller_config
        assert cfg != paper, v
        compiled_same = cfg.with_(mpc=cfg.mpc.__class__(**{**vars(cfg.mpc), "codegen": True}))
        # a structural change is one that needs another solver: the flag must say so
        assert (build_key(compiled_same) != build_key(paper)) == v.structural, v
        assert cfg.mpc.codegen is (not v.structural)


def _table(n: int = 500) -> np.ndarray:
    d = np.zeros((n, len(COLUMNS)))
    d[:, INDEX["t"]] = np.linspace(0.0, 10.0, n)
    d[:, INDEX["sigma_p_hat"]] = d[:, INDEX["sigma_p_true"]] = 2.6
    d[:, span("sigma_q_hat")] = d[:, span("sigma_q_true")] = 0.04
    return d


def test_a_constant_thrust_does_not_excite_the_gain_and_bias_apart():
    d = _table()
    d[:, INDEX["uT"]] = 25.7
    flat = excitation(d, 0.0)["translation_gram_ratio"]
    d[:, INDEX["uT"]] = 25.7 + 5.0 * np.sin(d[:, INDEX["t"]] * 3.0)  # a thrust that varies by 20 %
    varied = excitation(d, 0.0)["translation_gram_ratio"]
    assert flat < 1e-12 and varied > 1e-3  # the Gram matrix is singular only for the constant thrust


def test_the_mismatch_is_zero_when_the_estimates_are_the_truth_and_sums_the_parts_otherwise():
    d = _table()
    d[:, INDEX["uT"]] = 25.0
    assert np.allclose(mismatch(d, 0.0)["accel_mismatch_mps2"], 0.0)
    d[:, span("sigma_p0_hat").start + 2] = 0.5  # a vertical bias error alone
    m = mismatch(d, 0.0)
    assert m["accel_mismatch_mps2"][2] == pytest.approx(0.5)
    assert final_errors(d)["sigma_p0"] == pytest.approx(0.5)


def test_the_sensitivity_section_and_figure_are_built_from_the_outcomes(tmp_path):
    # the full version's path, on stand-in outcomes (flying 27 runs is the full reproduction's job)
    from quadftc.reproduce import recovery_figures as RF
    from quadftc.reproduce.figures import save
    from quadftc.reproduce.recovery_report import sensitivity_doc, sensitivity_lines
    from quadftc.reproduce.runner import Outcome

    def outcome(name, peak):
        m = {"recovery_time_s": 1.0, "max_err_post_fault_m": peak, "rmse_pre_fault_m": 0.003}
        m.update(mpc_fallbacks=0, constraints_violated=[])
        return Outcome(name, {}, "finished", None, m, {}, 0.0, _table())

    outcomes = {"paper-fault": outcome("paper-fault", 0.1)}
    for i, run in enumerate(rc.sensitivity_runs()):
        outcomes[run.name] = outcome(run.name, 0.05 + 0.01 * i)
    rows = sensitivity_doc(outcomes)
    assert len(rows) == 1 + len(rc.sensitivity_variations()) and rows[0]["param"] == "paper"
    text = "\n".join(sensitivity_lines({"sensitivity": rows, "sensitivity_quick": False}, {"sensitivity": "s.png"}))
    assert text.count("\n| ") >= len(rows) and "![sensitivity](s.png)" in text
    assert "Readings checked against the paper's text" in text
    path = save(RF.fig_sensitivity(rows), tmp_path / "s.png", 60)
    assert path.stat().st_size > 10_000  # axes, markers and labels, not an empty canvas
