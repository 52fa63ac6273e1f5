"""The FMU's FMI 2.0 behaviour at the raw API (fmpy's FMU2Slave), as Reference-FMUs would have it."""

from __future__ import annotations

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave, defaultCallbacks, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE

MG4 = 2.618 * 9.81 / 4  # hover thrust per rotor with Table 1 [N]


class Raw:
    """A bare FMU2Slave with a log recorder."""

    def __init__(self, path, tmp_path):
        self.md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.messages: list[str] = []
        self.fmu = FMU2Slave(
            guid=self.md.guid,
            unzipDirectory=extract(str(path), unzipdir=tmp_path / "fmu"),
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName="raw",
        )
        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(lambda env, name, status, cat, msg: self.messages.append(msg.decode()))
        cb.allocateMemory = defaultCallbacks.allocateMemory
        cb.freeMemory = defaultCallbacks.freeMemory
        self._cb = cb  # our FMU passes "%s" + text, so no formatting proxy is needed here
        self.fmu.instantiate(callbacks=cb)

    def get(self, *names):
        return self.fmu.getReal([self.vr[n] for n in names])

    def set(self, **values):
        self.fmu.setReal([self.vr[n] for n in values], list(values.values()))

    def start(self, **params):
        self.fmu.setupExperiment(startTime=0.0)
        if params:
            self.set(**params)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()


@pytest.fixture
def raw(quadrotor_fmu, tmp_path):
    r = Raw(quadrotor_fmu, tmp_path)
    yield r
    r.fmu.freeInstance()


def test_state_machine_guards(raw):
    with pytest.raises(FMICallException) as e:
        raw.fmu.doStep(0.0, 0.02)  # before initialization
    assert e.value.function == "fmi2DoStep"
    assert "fmi2DoStep is not allowed in state Instantiated" in raw.messages[-1]
    raw.start()
    with pytest.raises(FMICallException):
        raw.fmu.setupExperiment(startTime=0.0)
    with pytest.raises(FMICallException):
        raw.set(m=3.0)  # fixed parameter after initialization
    with pytest.raises(FMICallException):
        raw.set(p_x=1.0)  # outputs are never settable
    raw.set(T1=1.0)  # inputs are
    raw.fmu.terminate()
    with pytest.raises(FMICallException):
        raw.fmu.doStep(0.0, 0.02)


def test_unknown_or_wrongly_typed_value_reference_is_an_error(raw):
    raw.start()
    with pytest.raises(FMICallException) as e:
        raw.fmu.getReal([10_000])
    assert e.value.status == 3 and "Get Real is not allowed for value reference 10000." in raw.messages[-1]
    with pytest.raises(FMICallException):
        raw.fmu.getReal([raw.vr["full_kinematics"]])  # a Boolean
    with pytest.raises(FMICallException):
        raw.fmu.getString([0])
    assert raw.fmu.getBoolean([raw.vr["full_kinematics"]]) == [0]


def test_get_and_set_reach_every_variable(raw):
    reals = [v for v in raw.md.modelVariables if v.type == "Real"]
    settable = [v for v in reals if v.causality in ("parameter", "input")]
    raw.fmu.setupExperiment(startTime=0.0)
    raw.fmu.setReal([v.valueReference for v in settable], [float(v.start) for v in settable])
    raw.fmu.setBoolean([raw.vr["full_kinematics"]], [False])
    raw.fmu.enterInitializationMode()
    got = raw.fmu.getReal([v.valueReference for v in reals])
    assert np.all(np.isfinite(got))
    raw.fmu.exitInitializationMode()
    assert raw.fmu.getReal([v.valueReference for v in reals]) == got


def test_reset_gives_the_same_run_again(raw):
    def run():
        raw.start(p0_z=5.0)
        for k in range(10):
            raw.set(T1=MG4 + 0.1, T2=MG4, T3=MG4, T4=MG4 + 0.05)
            raw.fmu.doStep(k * 0.02, 0.02)
        return raw.get("p_x", "p_y", "p_z", "phi", "theta", "psi", "omega_x")

    first = run()
    raw.fmu.reset()
    assert run() == first  # bit-identical: reset restores every start value and the time grid


def test_invalid_parameter_is_reported_at_initialization(raw):
    raw.fmu.setupExperiment(startTime=0.0)
    raw.set(m=-1.0)
    raw.fmu.enterInitializationMode()
    with pytest.raises(FMICallException) as e:
        raw.fmu.exitInitializationMode()
    assert e.value.function == "fmi2ExitInitializationMode"
    assert "Parameter m = -1 must be positive." in raw.messages[-1]


def test_communication_point_must_match_the_fmu_time(raw):
    raw.start()
    raw.fmu.doStep(0.0, 0.02)
    with pytest.raises(FMICallException):
        raw.fmu.doStep(0.0, 0.02)  # going back in time
    assert "does not match the FMU time" in raw.messages[-1]


def test_step_not_a_multiple_of_h_ends_exactly_where_asked(raw):
    """0.0205 s steps: full substeps, a partial last one, then the next doStep completes the grid
    cell; the result equals stepping on the grid, because RK4 is exact for this polynomial motion."""
    raw.start(p0_z=10.0)  # free fall from rest: z = 10 - g t^2 / 2, a quadratic RK4 integrates exactly
    for k in range(40):
        raw.fmu.doStep(k * 0.0205, 0.0205)
    t = 40 * 0.0205
    assert raw.fmu.getRealStatus(2) == pytest.approx(t, abs=1e-15)  # fmi2LastSuccessfulTime: no drift
    # exact up to rounding: RK4 integrates a quadratic exactly, partial substeps included
    assert raw.get("p_z")[0] == pytest.approx(10.0 - 0.5 * 9.81 * t * t, abs=1e-12)
    assert raw.get("v_z")[0] == pytest.approx(-9.81 * t, abs=1e-12)  # linear: exact up to rounding
