"""A differently named FMU (RigidBodyWrench) through a mapping file; refusals; a failing doStep."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import numpy as np
import pytest

from quadftc.params import QuadrotorParams
from quadftc.plant import mapping as sig
from quadftc.plant.interface import Faults, FMICallError, InitialState, MappingError, PlantError
from quadftc.plant.mapping import Mapping
from quadftc.plant.runner import FmuPlant

RIGIDBODY_MAPPING = Path(__file__).parent / "fixtures" / "rigidbody.toml"
P = QuadrotorParams()
HOVER = np.full(4, P.m * P.g / 4)
INITIAL = InitialState(p=np.array([11.0, 0.0, 20.0]), v=np.array([0.0, 2.0, 0.0]))
PAPER_FAULT = Faults(bias=np.array([1.0, 0, 0, 1.0]), sigma_T=0.9, sigma_tau=np.full(3, 0.9))


def flight(plant, n=100, fault_at=50):
    cmds = HOVER + 0.1 * np.random.default_rng(7).standard_normal((n, 4))
    out = []
    for k, c in enumerate(cmds):
        if k == fault_at:
            plant.set_faults(PAPER_FAULT)
        out.append(plant.step(c))
    return np.array([np.concatenate([s.p, s.v, s.q, s.omega]) for s in out]), out


@pytest.fixture(scope="module")
def quadrotor_flight(quadrotor_fmu):
    with FmuPlant(quadrotor_fmu, initial=INITIAL) as plant:
        return flight(plant)


@pytest.mark.parametrize("fmt", ["toml", "json"])
def test_renamed_wrench_fmu_flies_like_the_quadrotor(rigidbody_fmu, quadrotor_flight, fmt, tmp_path):
    mapping = RIGIDBODY_MAPPING
    if fmt == "json":
        mapping = tmp_path / "rigidbody.json"
        mapping.write_text(json.dumps(tomllib.loads(RIGIDBODY_MAPPING.read_text())))
    with FmuPlant(rigidbody_fmu, mapping=mapping, params=P, initial=INITIAL) as plant:
        assert plant.binding.mode == "wrench" and plant.binding.rotor_faults is None
        x, states = flight(plant)
    expected, native = quadrotor_flight
    # Same eq. (1) and RK4 in another C file, wrench and faults formed by the runner with M, outputs
    # through mm/deg/datum conversions: agreement to rounding (1e-9 m over 2 s is a wide margin for
    # 2000 substeps of last-bit differences in the conversion factors)
    np.testing.assert_allclose(x, expected, rtol=0, atol=1e-9)
    assert states[-1].thrust == pytest.approx(native[-1].thrust, abs=1e-12)  # the wrench the runner sent
    np.testing.assert_allclose(states[-1].torque, native[-1].torque, atol=1e-12)  # numpy vs C products: rounding
    assert states[-1].sigma_T0 == pytest.approx(2.0, abs=1e-15)  # M bias = 1 + 1, computed by numpy: exact


def test_fmu_without_the_signals_is_refused_naming_them(rigidbody_fmu):
    with pytest.raises(MappingError) as e:
        FmuPlant(rigidbody_fmu)  # identity mapping: none of the standard names exist
    msg = str(e.value)
    assert "'RigidBodyWrench'" in msg and "identity" in msg
    assert "rotor thrusts T1, T2, T3, T4 or a wrench T, tau_x, tau_y, tau_z" in msg
    assert "missing state outputs: p_x, p_y, p_z, v_x, v_y, v_z, phi, theta, psi, omega_x, omega_y, omega_z" in msg


def _rigid_mapping(**changes):
    data = tomllib.loads(RIGIDBODY_MAPPING.read_text())
    for k, v in changes.items():
        if v is None:
            data["signals"].pop(k)
        else:
            data["signals"][k] = v
    return Mapping.from_dict(data, source="edited")


def test_mapping_problems_are_named(rigidbody_fmu):
    with pytest.raises(MappingError, match=r"p_z -> 'altitude': no such variable"):
        FmuPlant(rigidbody_fmu, mapping=_rigid_mapping(p_z="altitude"))
    with pytest.raises(MappingError, match=r"missing state outputs: psi"):
        FmuPlant(rigidbody_fmu, mapping=_rigid_mapping(psi=None))
    with pytest.raises(MappingError, match=r"p_x -> 'F.lift': is a input Real, needs a Real output or local"):
        FmuPlant(rigidbody_fmu, mapping=_rigid_mapping(p_x="F.lift"))
    with pytest.raises(MappingError, match=r"eff_1 -> 'init.vx': is a parameter Real, needs a Real input"):
        FmuPlant(rigidbody_fmu, mapping=_rigid_mapping(eff_1="init.vx"))
    with pytest.raises(MappingError, match=r"'vel.x' is mapped to more than one signal \(v_x, v_y\)"):
        FmuPlant(rigidbody_fmu, mapping=_rigid_mapping(v_y="vel.x"))
    with pytest.raises(MappingError, match=r"cannot take the parameters m"):
        FmuPlant(rigidbody_fmu, mapping=_rigid_mapping(m=None), params=P)  # explicit params must arrive
    with pytest.raises(MappingError, match=r"no initial-state parameters phi0"):
        FmuPlant(rigidbody_fmu, mapping=RIGIDBODY_MAPPING, initial=InitialState(q=np.array([0.1, 0, 0])))


def test_a_partly_mapped_fault_group_is_refused(quadrotor_fmu):
    subset = [*sig.ROTOR_COMMANDS, *sig.STATE, "eff_1"]
    with pytest.raises(MappingError, match=r"rotor fault inputs partially mapped: missing eff_2, eff_3, eff_4, bias_1"):
        FmuPlant(quadrotor_fmu, mapping=Mapping.from_dict({"signals": {s: s for s in subset}}))


def test_mapping_parameters_are_set_into_the_fmu_and_need_a_mapped_parameter(quadrotor_fmu):
    signals = {s: s for s in (*sig.ROTOR_COMMANDS, *sig.STATE, *sig.MASS)}
    with pytest.raises(MappingError, match=r"parameters: m is given a value but the FMU has no parameter mapped"):
        FmuPlant(quadrotor_fmu, mapping=Mapping.from_dict({"signals": signals, "parameters": {"m": 3.0}}))
    heavier = Mapping.from_dict({"signals": {**signals, "m": "m"}, "parameters": {"m": 3.0}})
    plant = FmuPlant(quadrotor_fmu, mapping=heavier)
    try:
        # the FMU flies the mapping's mass (its mass output), and the runner's hover command fits it
        assert plant.state().mass == 3.0 and plant.params.m == 3.0
        plant.reset()
        assert plant.state().mass == 3.0  # set again at every start
    finally:
        plant.close()


@pytest.mark.parametrize(
    "text,match",
    [
        ('[signals]\nT1 = "a"\nbogus = "b"\n', "unknown standard signal 'bogus'"),
        ('[signals]\np_x = { variable = "a", scale = 0 }\n', "scale must be a finite non-zero"),
        ('[signals]\np_x = { var = "a" }\n', "expected a variable name"),
        ("[signalz]\n", "expected a table 'signals'"),
        ("[signals\n", "cannot read it"),
        ('[signals]\nT1 = "a"\n[parameters]\nmass = 2.0\n', "unknown parameter 'mass'"),
        ("[parameters]\nm = -1.0\n", "parameter m: must be a finite positive number"),
    ],
)
def test_malformed_mapping_files(tmp_path, text, match):
    path = tmp_path / "m.toml"
    path.write_text(text)
    with pytest.raises(MappingError, match=match):
        Mapping.load(path)


def test_wind_on_an_fmu_without_wind_inputs_is_refused(rigidbody_fmu):
    with FmuPlant(rigidbody_fmu, mapping=RIGIDBODY_MAPPING) as plant:
        with pytest.raises(PlantError, match="wind"):
            plant.set_faults(Faults(wind=np.array([0.0, 1.0, 0.0])))
        plant.set_faults(PAPER_FAULT)  # wrench-level faults are fine on a wrench FMU (applied via M)


def test_failing_do_step_ends_the_run_cleanly(rigidbody_fmu):
    plant = FmuPlant(rigidbody_fmu, mapping=RIGIDBODY_MAPPING, fmu_parameters={"fail_time": 0.5})
    kept = []
    with pytest.raises(FMICallError) as e:
        for _ in range(100):
            kept.append(plant.step(HOVER))
    err = e.value
    assert (err.call, err.status) == ("fmi2DoStep", "fmi2Error")
    assert "fail_time = 0.5 s reached" in str(err)  # the FMU's own log message travels with the error
    assert len(kept) == 25 and kept[-1].t == 25 * 0.02  # the caller keeps its data (t = k dt, exact)
    assert plant.closed and plant.failure is err
    with pytest.raises(PlantError, match=r"closed.*fmi2DoStep"):
        plant.step(HOVER)
    plant.close()  # still harmless
