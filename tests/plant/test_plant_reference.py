"""ReferenceQuadrotor, the numpy model behind FmuPlant's stepping surface, reports what the
built-in FMU reports: state, applied wrench, equivalent faults and mass, sample by sample."""

from __future__ import annotations

import numpy as np
import pytest

from quadftc.params import INNER_PERIOD_S, QuadrotorParams
from quadftc.plant.interface import Faults, InitialState
from quadftc.plant.reference import ReferenceOptions, ReferenceQuadrotor
from quadftc.plant.runner import FmuPlant

P = QuadrotorParams()
HOVER = np.full(4, P.hover_thrust / 4)
INITIAL = InitialState(p=np.array([1.0, -2.0, 5.0]), v=np.array([0.0, 0.5, 0.0]))
FAULT = Faults(
    effectiveness=np.array([1.0, 0.8, 1.0, 1.0]),
    bias=np.array([1.0, 0.0, 0.0, 1.0]),
    sigma_T=0.9,
    sigma_tau=np.full(3, 0.9),
    wind=np.array([0.3, 0.0, -0.1]),
    mass_rate=-0.01,
)
FIELDS = ("p", "v", "q", "omega", "thrust", "torque", "sigma_T", "sigma_tau", "sigma_T0", "sigma_tau0", "mass")


def _fly(plant, n=100, fault_at=40):
    states = [plant.state()]
    for k in range(n):
        if k == fault_at:
            plant.set_faults(FAULT)
        wobble = 0.05 * np.array([np.sin(0.3 * k), np.cos(0.2 * k), -np.sin(0.1 * k), 0.0])
        states.append(plant.step(HOVER + wobble))
    return states


@pytest.mark.parametrize("tau_motor", [0.0, 0.03])
def test_reference_quadrotor_reports_what_the_fmu_reports(quadrotor_fmu, tau_motor):
    ref = ReferenceQuadrotor(initial=INITIAL, options=ReferenceOptions(tau_motor=tau_motor))
    with FmuPlant(quadrotor_fmu, initial=INITIAL, fmu_parameters={"tau_motor": tau_motor}) as fmu:
        expected = _fly(fmu)
    got = _fly(ref)
    for a, b in zip(got, expected, strict=True):
        assert (a.k, a.t) == (b.k, b.t)  # t = k dt from the integer count in both
        for name in FIELDS:
            # 2 s of 1 ms RK4 in C vs numpy: same algorithm, different operation order -> rounding only
            np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=0, atol=1e-11, err_msg=name)


def test_reset_starts_again_from_hover():
    plant = ReferenceQuadrotor(initial=INITIAL, options=ReferenceOptions(h=INNER_PERIOD_S))
    first = _fly(plant, n=20, fault_at=5)
    plant.reset()
    assert plant.k == 0 and plant.faults.is_healthy()
    assert plant.state().thrust == pytest.approx(P.hover_thrust, abs=1e-12)
    again = _fly(plant, n=20, fault_at=5)
    assert all(np.array_equal(a.p, b.p) for a, b in zip(first, again))  # deterministic


def test_rejects_a_bad_command():
    with pytest.raises(ValueError, match="4 finite thrusts"):
        ReferenceQuadrotor().step(np.array([1.0, np.nan, 1.0, 1.0]))
