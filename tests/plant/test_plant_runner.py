"""FmuPlant's API: stepping, reset, faults injected by the runner, life cycle and errors."""

from __future__ import annotations

import numpy as np
import pytest

from quadftc.params import QuadrotorParams
from quadftc.plant import mapping as sig
from quadftc.plant.interface import Faults, FMICallError, InitialState, MappingError, PlantError
from quadftc.plant.mapping import Mapping
from quadftc.plant.runner import FmuPlant

P = QuadrotorParams()
HOVER = np.full(4, P.m * P.g / 4)
PAPER_FAULT = Faults(bias=np.array([1.0, 0, 0, 1.0]), sigma_T=0.9, sigma_tau=np.full(3, 0.9))
INITIAL = InitialState(p=np.array([11.0, 0.0, 20.0]), v=np.array([0.0, 2.0, 0.0]))


def commands(n=60, seed=3):
    return HOVER + 0.2 * np.random.default_rng(seed).standard_normal((n, 4))


def flight(plant, faults=None, at=20, cmds=None):
    out = []
    for k, c in enumerate(commands() if cmds is None else cmds):
        if k == at and faults is not None:
            plant.set_faults(faults)
        out.append(plant.step(c))
    return out


def xs(states):
    return np.array([np.concatenate([s.p, s.v, s.q, s.omega]) for s in states])


def only(*groups) -> Mapping:
    """The built-in FMU seen through a mapping that exposes only these standard signals."""
    return Mapping.from_dict({"signals": {s: s for g in groups for s in g}}, source="test subset")


def test_steps_count_and_time(quadrotor_fmu):
    with FmuPlant(quadrotor_fmu, dt=0.01, initial=INITIAL) as plant:
        s0 = plant.state()
        assert (plant.k, s0.k, s0.t) == (0, 0, 0.0)
        np.testing.assert_array_equal(s0.p, INITIAL.p)
        s = plant.step(HOVER)
        assert (plant.k, s.k, plant.t) == (1, 1, 0.01) and plant.state() is s
        # hover: uniform motion, linear in t -> RK4 exact, rounding only
        np.testing.assert_allclose(s.p, INITIAL.p + INITIAL.v * 0.01, atol=1e-12)


def test_reset_repeats_the_run_and_heals_faults(quadrotor_fmu):
    with FmuPlant(quadrotor_fmu, initial=INITIAL) as plant:
        first = xs(flight(plant, PAPER_FAULT))
        plant.reset()
        assert plant.k == 0 and plant.faults.is_healthy()
        np.testing.assert_array_equal(plant.state().p, INITIAL.p)
        np.testing.assert_array_equal(xs(flight(plant, PAPER_FAULT)), first)  # bit-identical
        plant.reset(InitialState(p=np.array([0.0, 0.0, 5.0])))
        np.testing.assert_array_equal(plant.state().p, [0.0, 0.0, 5.0])


def test_two_plants_in_one_process_are_independent(quadrotor_fmu):
    with FmuPlant(quadrotor_fmu, instance_name="a") as a, FmuPlant(quadrotor_fmu, instance_name="b") as b:
        a.set_faults(PAPER_FAULT)
        sa, sb = flight(a), flight(b)
        alone = FmuPlant(quadrotor_fmu)
        np.testing.assert_array_equal(xs(sb), xs(flight(alone)))
        alone.close()
        assert not np.allclose(xs(sa), xs(sb))


def test_bad_commands_are_refused_without_closing(quadrotor_fmu):
    with FmuPlant(quadrotor_fmu) as plant:
        for bad in (np.zeros(3), [1.0, 2.0, np.nan, 0.0]):
            with pytest.raises(ValueError):
                plant.step(bad)
        assert plant.step(HOVER).k == 1


def test_closed_plant_raises_plant_error(quadrotor_fmu):
    plant = FmuPlant(quadrotor_fmu)
    plant.close()
    plant.close()  # idempotent
    assert plant.closed
    for call in (lambda: plant.step(HOVER), plant.state, lambda: plant.set_faults(Faults()), plant.reset):
        with pytest.raises(PlantError, match="closed"):
            call()


def test_fmu_parameters_are_checked_by_name(quadrotor_fmu):
    with pytest.raises(MappingError, match="'nope': no such variable"):
        FmuPlant(quadrotor_fmu, fmu_parameters={"nope": 1.0})
    with pytest.raises(MappingError, match="'p_x': is a output"):
        FmuPlant(quadrotor_fmu, fmu_parameters={"p_x": 1.0})
    with pytest.raises(PlantError, match=r"fmi2ExitInitializationMode.*tau_motor = -1"):
        FmuPlant(quadrotor_fmu, fmu_parameters={"tau_motor": -1.0})  # the FMU's own check, logged


def test_explicit_params_reach_the_fmu(quadrotor_fmu):
    heavy = QuadrotorParams(m=3.0)
    with FmuPlant(quadrotor_fmu, params=heavy, initial=InitialState(p=np.array([0.0, 0.0, 1.0]))) as plant:
        s = flight(plant, cmds=np.tile(np.full(4, 3.0 * P.g / 4), (50, 1)))[-1]
        assert s.mass == 3.0
        np.testing.assert_allclose(s.p, [0.0, 0.0, 1.0], atol=1e-12)  # hovers at its own m g: rounding only


def test_default_fmu_is_built_into_the_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("QUADFTC_CACHE", str(tmp_path))
    with FmuPlant() as plant:
        assert tmp_path in plant.fmu_path.parents
        assert plant.binding.mode == "rotor" and plant.binding.rotor_faults is not None


def test_runner_side_rotor_faults_equal_the_native_ones(quadrotor_fmu):
    f = Faults(effectiveness=np.array([0.8, 1.0, 0.9, 1.0]), bias=np.array([1.0, 0.0, 0.0, 1.0]))
    with FmuPlant(quadrotor_fmu, initial=INITIAL) as native:
        expected = flight(native, f)
    with FmuPlant(quadrotor_fmu, initial=INITIAL, mapping=only(sig.ROTOR_COMMANDS, sig.STATE, sig.INITIAL_STATE)) as p:
        assert p.binding.rotor_faults is None
        got = flight(p, f)
    # eff*T + bias in numpy then M in C, vs all in C: rounding only
    np.testing.assert_allclose(xs(got), xs(expected), atol=1e-12)
    # equivalent faults computed by the runner from what it injected (same M) match the FMU's
    np.testing.assert_allclose(got[-1].sigma_tau, expected[-1].sigma_tau, atol=1e-13)  # numpy inv vs C Gauss-Jordan
    np.testing.assert_allclose(got[-1].sigma_tau0, expected[-1].sigma_tau0, atol=1e-13)  # same: rounding only
    assert np.isnan(got[-1].thrust) and np.isnan(got[-1].mass)  # unknown without the FMU's outputs


def test_native_sigmas_without_native_rotor_faults_keep_the_order(quadrotor_fmu):
    """The runner folds M bias into the FMU's sigma0 so that bias is not scaled by sigma."""
    f = Faults(
        effectiveness=np.array([0.9, 1.0, 1.0, 0.95]),
        bias=np.array([1.0, 0, 0, 1.0]),
        sigma_T=0.9,
        sigma_tau=np.array([0.9, 0.8, 0.7]),
        sigma_T0=0.1,
    )
    with FmuPlant(quadrotor_fmu) as native:
        expected = flight(native, f)
    mapping = only(sig.ROTOR_COMMANDS, sig.STATE, sig.WRENCH_FAULTS, sig.APPLIED_WRENCH)
    with FmuPlant(quadrotor_fmu, mapping=mapping) as p:
        got = flight(p, f)
    np.testing.assert_allclose(xs(got), xs(expected), atol=1e-12)  # rounding only
    assert got[-1].thrust == pytest.approx(expected[-1].thrust, abs=1e-12)  # same wrench, other operation order


def test_wrench_faults_reach_a_rotor_input_fmu_through_the_allocation(quadrotor_fmu):
    """An FMU that takes rotor thrusts only is commanded M^-1 (the faulty wrench of M T): the
    flight is the one of the FMU applying the same faults natively."""
    f = Faults(
        effectiveness=np.array([0.9, 1.0, 1.0, 0.95]),
        bias=np.array([1.0, 0, 0, 1.0]),
        sigma_T=0.9,
        sigma_tau=np.array([0.9, 0.8, 0.7]),
        sigma_T0=0.1,
        sigma_tau0=np.array([0.01, -0.02, 0.005]),
    )
    with FmuPlant(quadrotor_fmu, initial=INITIAL) as native:
        expected = flight(native, f)
    with FmuPlant(quadrotor_fmu, initial=INITIAL, mapping=only(sig.ROTOR_COMMANDS, sig.STATE, sig.INITIAL_STATE)) as p:
        got = flight(p, f)
    # M^-1 in numpy then M in C, vs the faults formed in C: rounding only
    np.testing.assert_allclose(xs(got), xs(expected), atol=1e-9)
    np.testing.assert_allclose(got[-1].sigma_tau, expected[-1].sigma_tau, atol=1e-13)  # numpy inv vs C: rounding


def test_unsupported_faults_are_refused_clearly(quadrotor_fmu):
    with FmuPlant(quadrotor_fmu, mapping=only(sig.ROTOR_COMMANDS, sig.STATE)) as p:
        p.set_faults(PAPER_FAULT)  # wrench-level: applied through M (test above)
        with pytest.raises(PlantError, match="wind"):
            p.set_faults(Faults(wind=np.array([1.0, 0, 0])))
        with pytest.raises(PlantError, match="mass_rate"):
            p.set_faults(Faults(mass_rate=-0.1))
        assert p.step(HOVER).k == 1  # refusing a fault does not end the run


def test_instantiate_failure_is_an_fmi_call_error(quadrotor_fmu, tmp_path):
    """A GUID mismatch (modelDescription edited after the build) makes fmi2Instantiate return NULL."""
    import zipfile

    bad = tmp_path / "bad.fmu"
    with zipfile.ZipFile(quadrotor_fmu) as src, zipfile.ZipFile(bad, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "modelDescription.xml":
                data = data.replace(b'guid="{', b'guid="{0')
            dst.writestr(item, data)
    with pytest.raises(FMICallError) as e:
        FmuPlant(bad)
    assert e.value.call == "fmi2Instantiate" and "wrong GUID" in str(e.value)
