"""ScenarioSpec.with_overrides: the one way a preset gets its command-line, API and study variations."""

from __future__ import annotations

import pytest

from quadftc.sim.presets import preset
from quadftc.sim.scenario import ControllerOverrides, InitialSpec, RotorBias


def test_a_controller_override_changes_only_the_settings_given():
    base = preset("paper-fault-noadapt")
    assert base.controller.adapt is False
    spec = base.with_overrides(controller={"T_bar": 6})
    assert spec.controller == ControllerOverrides(adapt=False, T_bar=6.0)
    assert spec.model_dump(exclude={"controller"}) == base.model_dump(exclude={"controller"})


def test_a_controller_model_counts_only_its_fields_that_were_set():
    spec = preset("paper-fault-noadapt").with_overrides(controller=ControllerOverrides(T_bar=6))
    assert spec.controller.adapt is False and spec.controller.T_bar == 6.0


def test_other_fields_are_replaced_whole_and_none_keeps_a_field():
    base = preset("paper-fault")
    fault = RotorBias(at_s=2.0, rotor=1, bias_n=1.0)
    spec = base.with_overrides(duration_s=5.0, faults=[fault], initial=InitialSpec(p=[0.0, 0.0, 1.0]), description=None)
    assert spec.duration_s == 5.0 and spec.faults == [fault] and spec.initial.p == [0.0, 0.0, 1.0]
    assert spec.initial.v == InitialSpec().v  # replaced whole: the default, not the preset's
    assert spec.description == base.description
    assert base.with_overrides() == base


def test_unknown_fields_are_refused_clearly():
    with pytest.raises(ValueError, match=r"unknown scenario field.*colour"):
        preset("paper-fault").with_overrides(colour="red")
    with pytest.raises(ValueError, match=r"unknown controller field.*gain"):
        preset("paper-fault").with_overrides(controller={"gain": 2.0})


def test_the_result_is_validated_again():
    with pytest.raises(ValueError, match="after the run's end"):
        preset("paper-fault").with_overrides(duration_s=5.0)  # the paper's fault is at 15 s
