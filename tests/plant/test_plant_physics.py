"""The Quadrotor FMU against closed forms and an independent numpy RK4 of eq. (1), via FmuPlant."""

from __future__ import annotations

import numpy as np
import pytest

from quadftc.params import QuadrotorParams
from quadftc.plant.allocation import equivalent_faults
from quadftc.plant.interface import Faults, InitialState
from quadftc.plant.reference import ReferenceOptions, ReferencePlant
from quadftc.plant.runner import FmuPlant

P = QuadrotorParams()
MG4 = P.m * P.g / 4  # hover thrust per rotor [N]
L = P.l
HOVER = np.full(4, MG4)


@pytest.fixture
def plant(quadrotor_fmu):
    with FmuPlant(quadrotor_fmu, initial=InitialState(p=np.array([1.0, 2.0, 3.0]))) as p:
        yield p


def fly(plant, cmd, n):
    s = None
    for _ in range(n):
        s = plant.step(cmd)
    return s


def test_hover_stays_put(plant):
    s = fly(plant, HOVER, 500)
    assert s.k == 500 and s.t == 500 * 0.02  # t = k dt from the integer count: exact, no tolerance
    # m g / 4 per rotor cancels gravity to rounding; 1e-12 m leaves room for 10^4 RK4 substeps of it
    np.testing.assert_allclose(s.p, [1.0, 2.0, 3.0], atol=1e-12)
    np.testing.assert_allclose(np.concatenate([s.v, s.q, s.omega]), 0.0, atol=1e-12)


def test_free_fall(plant):
    s = fly(plant, np.zeros(4), 50)
    t = 1.0
    # z(t) is quadratic in t, which RK4 integrates exactly: only rounding remains
    assert s.p[2] == pytest.approx(3.0 - 0.5 * P.g * t**2, abs=1e-12)
    assert s.v[2] == pytest.approx(-P.g * t, abs=1e-12)
    assert s.thrust == 0.0


def test_pure_yaw_torque_gives_the_analytic_rate(plant):
    d = 0.1  # rotor pattern d (-1, 1, -1, 1): no thrust change, tau = (0, 0, 4 l d) by eq. (2)
    s = fly(plant, HOVER + d * np.array([-1, 1, -1, 1]), 50)
    t, tau = 1.0, 4 * L * d
    np.testing.assert_allclose(s.torque, [0.0, 0.0, tau], atol=1e-15)  # a few sums of O(1) numbers: 1 ulp level
    # omega_z = tau t / Izz and psi = tau t^2 / (2 Izz) are polynomials RK4 integrates exactly
    assert s.omega[2] == pytest.approx(tau * t / P.Izz, rel=1e-12)  # rounding of 1000 substeps, ~1e-16 each
    assert s.q[2] == pytest.approx(tau * t**2 / (2 * P.Izz), rel=1e-12)
    np.testing.assert_allclose(s.p, [1.0, 2.0, 3.0], atol=1e-12)  # yaw alone does not move the body


def test_pure_roll_torque_gives_the_analytic_rate(plant):
    d = 0.01  # pattern (0, -d, 0, d): tau_x = 2 l d, no thrust, pitch or yaw change
    s = fly(plant, HOVER + d * np.array([0, -1, 0, 1]), 25)
    t, tau = 0.5, 2 * L * d
    np.testing.assert_allclose(s.torque, [tau, 0.0, 0.0], atol=1e-15)  # a few sums of O(1) numbers: 1 ulp level
    assert s.omega[0] == pytest.approx(tau * t / P.Ixx, rel=1e-12)  # omega x I omega = 0 for one axis
    assert s.q[0] == pytest.approx(tau * t**2 / (2 * P.Ixx), rel=1e-12)  # quadratic: RK4 exact, rounding only


@pytest.mark.parametrize("rotor", range(4))
def test_rotor_allocation_signs(plant, rotor):
    cmd = HOVER.copy()
    cmd[rotor] += 1.0
    s = plant.step(cmd)
    # docs/paper-notes.md: M = [[1,1,1,1],[0,-l,0,l],[l,0,-l,0],[-l,l,-l,l]], column = rotor; exact arithmetic
    columns = [[1, 0, L, -L], [1, -L, 0, L], [1, 0, -L, -L], [1, L, 0, L]]
    np.testing.assert_allclose([s.thrust - 4 * MG4, *s.torque], columns[rotor], atol=1e-14)


def test_paper_fault_wrench(plant):
    plant.step(HOVER)
    plant.set_faults(Faults(bias=np.array([1.0, 0, 0, 1.0]), sigma_T=0.9, sigma_tau=np.full(3, 0.9)))
    cmd = HOVER + 0.2 * np.array([1.0, -1.0, 0.5, 0.0])
    before = plant.state()
    s = plant.step(cmd)
    assert before.thrust == pytest.approx(4 * MG4, abs=1e-12)  # sample at k not re-read: faults act from k+1
    u = P.allocation @ cmd
    # T = 0.9 uT + 2 N, tau = 0.9 u_tau + [l, l, 0] (docs/paper-notes.md); 1e-12 is rounding of a 4x4 product
    assert s.thrust == pytest.approx(0.9 * u[0] + 2.0, abs=1e-12)
    np.testing.assert_allclose(s.torque, 0.9 * u[1:] + [L, L, 0.0], atol=1e-12)
    # the equivalent parameters are 4x4 products and a Gauss-Jordan inverse in C: rounding only
    assert (s.sigma_T, s.sigma_T0) == (pytest.approx(0.9, abs=1e-13), pytest.approx(2.0, abs=1e-13))
    np.testing.assert_allclose(s.sigma_tau, 0.9, atol=1e-13)
    np.testing.assert_allclose(
        s.sigma_tau0, [L, L, 0.0], atol=1e-15
    )  # M bias: products with 0 and 1, exact up to 1 ulp


def test_non_uniform_effectiveness_reports_the_diagonal(plant):
    f = Faults(
        effectiveness=np.array([0.7, 1.0, 0.9, 1.0]),
        bias=np.array([0.0, 0.5, 0.0, 0.0]),
        sigma_T0=0.3,
        sigma_tau=np.array([1.0, 0.95, 1.0]),
    )
    plant.set_faults(f)
    s = plant.step(HOVER)
    A = np.diag([1, 1, 0.95, 1]) @ P.allocation @ np.diag(f.effectiveness) @ np.linalg.inv(P.allocation)
    # diag(sigma) M diag(eff) M^-1 computed by numpy here, by Gauss-Jordan in C: rounding only
    np.testing.assert_allclose([s.sigma_T, *s.sigma_tau], np.diag(A), atol=1e-13)
    np.testing.assert_allclose([s.sigma_T0, *s.sigma_tau0], P.allocation @ f.bias + [0.3, 0, 0, 0], atol=1e-15)  # 1 ulp
    eq = equivalent_faults(f, P.allocation)
    np.testing.assert_allclose(eq.sigma, np.diag(A), atol=1e-13)  # the runner's numpy helper: same rounding bound


def _scenario(seed):
    rng = np.random.default_rng(seed)
    return HOVER + 0.3 * rng.standard_normal((100, 4))


@pytest.mark.parametrize(
    "options,fmu_parameters",
    [
        (ReferenceOptions(), {}),
        (
            ReferenceOptions(tau_motor=0.03, drag=0.4, full_kinematics=True),
            {"tau_motor": 0.03, "drag": 0.4, "full_kinematics": True},
        ),
    ],
    ids=["paper-model", "all-options-on"],
)
def test_agrees_with_an_independent_numpy_rk4(quadrotor_fmu, options, fmu_parameters):
    initial = InitialState(
        p=np.array([11.0, 0.0, 20.0]),
        v=np.array([0.0, 2.0, 0.0]),
        q=np.array([0.05, -0.03, 0.2]),
        omega=np.array([0.1, -0.2, 0.3]),
    )
    faults = Faults(
        effectiveness=np.array([0.9, 1.0, 0.8, 1.0]),
        bias=np.array([1.0, 0, 0, 1.0]),
        sigma_T=0.95,
        sigma_tau=np.array([0.9, 1.0, 0.85]),
        sigma_T0=-0.2,
        sigma_tau0=np.array([0.01, -0.02, 0.0]),
        wind=np.array([0.5, -0.3, 0.1]),
        mass_rate=-0.01,
    )
    ref = ReferencePlant(options=options, initial=initial, motor0=HOVER)  # the runner settles the lag at hover
    with FmuPlant(quadrotor_fmu, initial=initial, fmu_parameters=fmu_parameters) as plant:
        for k, cmd in enumerate(_scenario(1)):
            f = faults if k >= 40 else Faults()
            if k == 40:
                plant.set_faults(f)
            s = plant.step(cmd)
            x = ref.step(cmd, 0.02, f)
    # 2 s of 1 ms RK4 in C vs numpy: same algorithm, different operation order -> rounding only
    np.testing.assert_allclose(np.concatenate([s.p, s.v, s.q, s.omega]), x, rtol=0, atol=1e-9)
    assert s.mass == pytest.approx(ref.mass, abs=1e-12)  # linear in t in both: rounding only


def test_motor_lag_follows_the_first_order_response(quadrotor_fmu):
    tau_m = 0.05
    with FmuPlant(quadrotor_fmu, fmu_parameters={"tau_motor": tau_m}) as plant:
        assert plant.state().thrust == pytest.approx(4 * MG4, abs=1e-12)  # lag settled at hover; sum of 4: rounding
        for k in range(1, 11):
            s = plant.step(HOVER + 1.0)
            # exact solution of the lag, evaluated by the FMU at the step ends: rounding only
            assert s.thrust == pytest.approx(4 * MG4 + 4.0 * (1 - np.exp(-0.02 * k / tau_m)), abs=1e-12)
    with FmuPlant(quadrotor_fmu) as plant:
        # off by default: instantaneous (sum of 4 thrusts: rounding only)
        assert plant.step(HOVER + 1.0).thrust == pytest.approx(4 * MG4 + 4.0, abs=1e-12)


def test_linear_drag_decays_the_velocity(quadrotor_fmu):
    c = 0.5
    initial = InitialState(v=np.array([2.0, -1.0, 0.0]))
    with FmuPlant(quadrotor_fmu, initial=initial, fmu_parameters={"drag": c}) as plant:
        s = fly(plant, HOVER, 50)
    # v(t) = v0 exp(-c t / m); RK4 with h = 1 ms has relative error ~ (c h / m)^4 / 120, far below 1e-12
    np.testing.assert_allclose(s.v[:2], [2.0 * np.exp(-c / P.m), -np.exp(-c / P.m)], rtol=1e-12)
    with FmuPlant(quadrotor_fmu, initial=initial) as plant:
        np.testing.assert_allclose(fly(plant, HOVER, 50).v[:2], [2.0, -1.0], rtol=1e-14)  # off: v' = 0, only ulps


def _zyx_from_matrix(R):
    return np.array([np.arctan2(R[2, 1], R[2, 2]), -np.arcsin(R[2, 0]), np.arctan2(R[1, 0], R[0, 0])])


def _rx(a):
    return np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])


def _ry(a):
    return np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])


def test_full_kinematics_matches_the_rotation_matrix(quadrotor_fmu):
    """Constant body rate w about y from roll phi0 (no torque; omega x I omega = 0 for one axis):
    R(t) = Rx(phi0) Ry(w t) exactly; its ZYX angles are what q' = W(q) omega must give."""
    phi0, w = 0.4, 0.5
    initial = InitialState(q=np.array([phi0, 0.0, 0.0]), omega=np.array([0.0, w, 0.0]))
    with FmuPlant(quadrotor_fmu, initial=initial, fmu_parameters={"full_kinematics": True}) as plant:
        s = fly(plant, HOVER, 50)
    # RK4 global error ~ h^4 |q^(5)| t with h = 1 ms: < 1e-11; 1e-10 leaves margin
    np.testing.assert_allclose(s.q, _zyx_from_matrix(_rx(phi0) @ _ry(w * 1.0)), atol=1e-10)
    with FmuPlant(quadrotor_fmu, initial=initial) as plant:  # default q' = omega: theta = w t, phi constant
        np.testing.assert_allclose(fly(plant, HOVER, 50).q, [phi0, w * 1.0, 0.0], atol=1e-12)  # linear: rounding


def test_mass_rate_scales_mass_and_inertia_and_clamps(quadrotor_fmu):
    with FmuPlant(quadrotor_fmu, fmu_parameters={"m_min": 2.5}) as plant:
        plant.set_faults(Faults(mass_rate=-0.1))
        s = fly(plant, HOVER, 25)
        assert s.mass == pytest.approx(P.m - 0.05, abs=1e-12)  # linear in t, exact
        s = fly(plant, HOVER, 50)
        assert s.mass == 2.5  # clamped at m_min: max() returns it exactly
    d = 0.1  # pure yaw torque on a vehicle losing mass: omega_z' = tau / (Izz m(t) / m0)
    with FmuPlant(quadrotor_fmu) as plant:
        plant.set_faults(Faults(mass_rate=-0.2))
        s = fly(plant, HOVER + d * np.array([-1, 1, -1, 1]), 50)
    tau, rate = 4 * L * d, -0.2
    expected = tau * P.m / (P.Izz * rate) * np.log((P.m + rate * 1.0) / P.m)  # integral of tau m0 / (Izz m(t))
    # RK4 of a smooth 1/m(t) integrand with h = 1 ms: error ~ h^4, far below 1e-10
    assert s.omega[2] == pytest.approx(expected, abs=1e-10)


def test_wind_is_an_inertial_force(plant):
    plant.set_faults(Faults(wind=np.array([1.0, -2.0, 0.5])))
    s = fly(plant, HOVER, 50)
    # constant force: p = p0 + F t^2 / (2 m), quadratic -> exact
    expected = np.array([1.0, 2.0, 3.0]) + np.array([1.0, -2.0, 0.5]) / (2 * P.m)
    np.testing.assert_allclose(s.p, expected, atol=1e-12)  # quadratic -> RK4 exact, rounding only
