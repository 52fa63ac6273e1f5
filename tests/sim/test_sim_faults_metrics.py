"""Fault schedule and metrics: pure functions against hand-computed values."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from quadftc.sim.faults import FaultSchedule, at_first_free_step, gust_force
from quadftc.sim.metrics import AppliedFault, ConstraintLimits, constraint_violations, fault_windows, recovery_time
from quadftc.sim.presets import PRESETS, preset
from quadftc.sim.scenario import ClearFaults, Gust, RotorLoE, ScenarioSpec


def test_paper_fault_switches_on_at_step_750_exactly():
    sched = FaultSchedule(preset("paper-fault").faults, dt=0.02)
    healthy, faulty = sched.faults_at(749), sched.faults_at(750)
    assert healthy.is_healthy()
    assert list(faulty.bias) == [1.0, 0.0, 0.0, 1.0]
    assert faulty.sigma_T == 0.9 and list(faulty.sigma_tau) == [0.9, 0.9, 0.9]


def test_gust_is_a_one_minus_cos_pulse_peaking_at_mid_duration():
    g = Gust(peak_n=[2.0, 0.0, 0.0], duration_s=5.0, at_s=15.0)
    assert gust_force(g, 2.5)[0] == pytest.approx(2.0, abs=1e-12)  # peak at the middle
    assert gust_force(g, 0.0)[0] == pytest.approx(0.0, abs=1e-12)
    assert gust_force(g, 5.01)[0] == 0.0 and gust_force(g, -0.01)[0] == 0.0


def test_clear_resets_and_later_faults_apply_again():
    sched = FaultSchedule(
        [
            RotorLoE(rotor=2, effectiveness=0.5, at_s=1.0),
            ClearFaults(at_s=2.0),
            RotorLoE(rotor=3, effectiveness=0.7, at_s=3.0),
        ],
        dt=0.02,
    )
    assert sched.faults_at(60).effectiveness[1] == 0.5
    assert sched.faults_at(120).is_healthy()
    assert list(sched.faults_at(150).effectiveness) == [1.0, 1.0, 0.7, 1.0]


def test_a_fault_in_the_past_is_refused():
    sched = FaultSchedule([], dt=0.02)
    with pytest.raises(ValueError, match="past"):
        sched.add(RotorLoE(rotor=1, effectiveness=0.5, at_s=1.0), now_k=100)


def test_a_fault_at_a_step_computed_but_not_shown_moves_to_the_first_step_not_computed():
    """Steps 0..99 shown, 100..105 computed ahead: a fault asked at 101 flies at 106 ('now')."""
    loe = RotorLoE(rotor=1, effectiveness=0.5, at_s=101 * 0.02)
    moved = at_first_free_step(loe, seen_k=100, next_k=106, dt=0.02)
    assert moved.at_s is None and moved.model_copy(update={"at_s": loe.at_s}) == loe
    on_time = RotorLoE(rotor=1, effectiveness=0.5, at_s=106 * 0.02)
    assert at_first_free_step(on_time, seen_k=100, next_k=106, dt=0.02) is on_time
    now = RotorLoE(rotor=1, effectiveness=0.5)
    assert at_first_free_step(now, seen_k=100, next_k=106, dt=0.02) is now
    with pytest.raises(ValueError, match=r"in the past \(the run is at 2\.000 s\)"):
        at_first_free_step(RotorLoE(rotor=1, effectiveness=0.5, at_s=99 * 0.02), seen_k=100, next_k=106, dt=0.02)


@pytest.mark.parametrize(
    "bad",
    [
        {"kind": "rotor_loe", "rotor": 5, "effectiveness": 0.5},
        {"kind": "rotor_loe", "rotor": 1, "effectiveness": 1.5},
        {"kind": "rotor_loe", "rotor": 1, "effectiveness": float("nan")},
        {"kind": "warp_drive"},
    ],
)
def test_invalid_fault_specs_are_rejected_with_a_reason(bad):
    with pytest.raises(ValidationError):
        ScenarioSpec.model_validate({"faults": [bad]})


def test_recovery_time_counts_until_the_error_stays_inside_the_band():
    t = np.arange(10) * 1.0
    err = np.array([0, 0, 0.1, 0.2, 0.06, 0.04, 0.07, 0.03, 0.02, 0.01])
    assert recovery_time(t, err, t_fault=2.0) == pytest.approx(5.0)  # last outside at t=6 -> back at 7
    assert recovery_time(t, np.zeros(10), t_fault=2.0) == 0.0
    assert recovery_time(t, np.full(10, 0.1), t_fault=2.0) is None


def test_constraint_check_names_what_was_violated():
    b = ConstraintLimits(hover_thrust=25.0, thrust=1.5, torque=2.0, attitude=0.5)
    ok = constraint_violations(np.array([25.0, 26.5]), np.zeros((2, 3)), np.zeros((2, 3)), b)
    bad = constraint_violations(np.array([26.6]), np.array([[2.1, 0, 0]]), np.array([[0.6, 0, 0]]), b)
    assert ok == [] and bad == ["thrust_command", "torque_command", "attitude"]


def test_every_preset_is_a_valid_spec():
    for name, spec in PRESETS.items():
        assert ScenarioSpec.model_validate(spec.model_dump()) == spec, name


def test_fault_windows_close_at_the_next_later_event():
    t = np.arange(10.0)
    err = np.array([0.0, 0.0, 0.3, 0.2, 0.0, 0.0, 0.4, 0.1, 0.0, 0.0])
    faults = [AppliedFault(6.0, "clear"), AppliedFault(2.0, "rotor_loe"), AppliedFault(2.0, "rotor_bias")]
    first, second, third = fault_windows(t, err, faults)
    # the two at 2 s share the window [2, 6): peak 0.3, back in the band at 4 s, mean of 2..5
    assert (first["kind"], second["kind"], third["kind"]) == ("rotor_loe", "rotor_bias", "clear")
    assert first == {**second, "kind": "rotor_loe"}
    assert (first["until_s"], first["peak_err_m"], first["recovery_time_s"]) == (6.0, 0.3, 2.0)
    assert first["mean_err_last_5s_m"] == pytest.approx(0.125)
    # the last window runs to the end of the run: [6, 9], last 5 s = all of it
    assert (third["until_s"], third["peak_err_m"], third["recovery_time_s"]) == (9.0, 0.4, 2.0)
    assert third["mean_err_last_5s_m"] == pytest.approx(0.125)
    assert fault_windows(t, np.full(10, 0.1), [AppliedFault(1.0, "gust")])[0]["recovery_time_s"] is None
