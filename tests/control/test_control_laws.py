"""Each law against hand-computed values, and the signs of the adaptive laws against the
Lyapunov functions (14), (41) on frozen instances."""

import math

import numpy as np
import pytest

from quadftc.control.adaptive import inner_rates, lyapunov_p, lyapunov_q, outer_rates
from quadftc.control.config import ControllerConfig
from quadftc.control.geometry import lemma1_attitude, thrust_direction
from quadftc.control.inner import InnerLoop, reference_derivatives
from quadftc.control.mixer import Mixer
from quadftc.control.mpc import MPCStats
from quadftc.control.outer import OuterSample

CFG = ControllerConfig.paper()
P = CFG.params
G = np.array([0.0, 0.0, P.g])


def _outer_sample(q_r, u_T=P.hover_thrust, k=0) -> OuterSample:
    z = np.zeros(3)
    return OuterSample(k, k * CFG.dt, np.asarray(q_r, float), u_T, P.m, z, z, MPCStats.empty())


def test_thrust_direction_hand_values():
    assert np.allclose(thrust_direction(np.zeros(3)), [0, 0, 1], atol=1e-15)  # exact at zero angles up to rounding
    # pure pitch theta: [sin theta, 0, cos theta]; pure roll phi: [0, -sin phi, cos phi]
    assert np.allclose(
        thrust_direction(np.array([0, 0.3, 0])), [math.sin(0.3), 0, math.cos(0.3)], atol=1e-15
    )  # closed form, rounding of sin/cos
    assert np.allclose(
        thrust_direction(np.array([0.3, 0, 0])), [0, -math.sin(0.3), math.cos(0.3)], atol=1e-15
    )  # closed form, rounding of sin/cos
    r = thrust_direction(np.array([0.1, -0.2, 0.7]))
    assert abs(np.linalg.norm(r) - 1) < 1e-15  # unit vector up to rounding


def test_virtual_control_and_lemma1_hand_values():
    from quadftc.control.mpc import LyapunovMPC

    mpc = LyapunovMPC(CFG)
    e_p, e_v = np.array([0.1, 0.0, 0.0]), np.zeros(3)
    u_p = mpc.virtual_control(e_p, e_v, P.m, np.zeros(3), np.zeros(3))
    # s_p = 0.5 e_p = [0.05, 0, 0]; u_p = m(-7 s_p + g) = m [-0.35, 0, 9.81]
    assert np.allclose(u_p, P.m * np.array([-0.35, 0.0, 9.81]), atol=1e-14)  # a few multiplications of O(10) numbers
    q0, u0T = lemma1_attitude(u_p, 0.0)
    assert q0[0] == 0.0 and q0[2] == 0.0
    assert q0[1] == pytest.approx(math.atan2(-0.35, 9.81), abs=1e-15)  # same atan2 call
    assert u0T == pytest.approx(P.m * math.hypot(0.35, 9.81), rel=1e-15)  # hypot vs norm: last-bit rounding
    # (21): r(q0) u0_T = u_p exactly, for any yaw psi0 and any direction (asin is the exact inverse)
    rng = np.random.default_rng(3)
    for _ in range(20):
        up = rng.normal(0, 3, 3) + [0, 0, 25]
        psi0 = rng.uniform(-1, 1)
        q, uT = lemma1_attitude(up, psi0)
        assert q[2] == psi0
        assert np.allclose(
            thrust_direction(q) * uT, up, atol=1e-12
        )  # reconstruction of an O(25) N vector: rounding of asin/atan2 and products


def test_mixer_inverts_allocation():
    mix = Mixer(P)
    M = P.allocation
    assert np.allclose(mix.matrix_inverse @ M, np.eye(4), atol=1e-14)  # 4x4 inverse, entries O(1/l)
    rotors = mix.rotors(P.hover_thrust, np.zeros(3))
    assert np.allclose(rotors, P.hover_thrust / 4, atol=1e-14)  # hover: equal rotors
    u_tau = np.array([0.1, -0.2, 0.05])
    T, tau = mix.wrench(mix.rotors(26.0, u_tau))
    assert pytest.approx(26.0, abs=1e-13) == T and np.allclose(
        tau, u_tau, atol=1e-14
    )  # forward/back through M and M^-1: rounding of O(26) N
    # the paper's fault, +1 N on rotors 1 and 4, maps to sigma_T0 = 2, sigma_tau0 = [l, l, 0]
    T0, tau0 = mix.wrench(np.array([1.0, 0.0, 0.0, 1.0]))
    assert T0 == 2.0 and np.allclose(tau0, [P.l, P.l, 0.0], atol=1e-15)  # exact integer sums except l


def test_outer_law_signs_decrease_Vp_on_a_frozen_instance():
    """dVp/dt along (11) with (17), at the Lemma-1 command, equals -c_p ||s_p||^2: the adaptive
    terms cancel the estimation-error cross terms exactly; with flipped signs they do not."""
    rng = np.random.default_rng(7)
    kp, kp0, cp, lp = 0.1, 1.0, CFG.gains.c_p, CFG.gains.lambda_p
    sig_p, sig_p0 = 2.9, np.array([0.05, -0.03, 0.4])  # the true (faulty) parameters
    for _ in range(10):
        e_p, e_v = rng.normal(0, 0.3, 3), rng.normal(0, 0.3, 3)
        s_hat_p, s_hat_p0 = 2.618 + rng.normal(0, 0.1), rng.normal(0, 0.1, 3)
        pdd = rng.normal(0, 0.2, 3)
        s_p = lp * e_p + e_v
        u_p = s_hat_p * (-cp * s_p - lp * e_v + G - s_hat_p0 + pdd)  # (12)
        q_r, u_T = lemma1_attitude(u_p, 0.0)
        s_dot = lp * e_v - G + thrust_direction(q_r) * u_T / sig_p + sig_p0 - pdd  # (11), true parameters
        rp, rp0 = outer_rates(s_p, u_T, q_r, s_hat_p, kp, kp0)

        def V(h, sign=1.0, s=s_p, ds=s_dot, a=s_hat_p, ra=rp, b=s_hat_p0, rb=rp0):
            return lyapunov_p(s + h * ds, a + sign * h * ra, b + sign * h * rb, sig_p, sig_p0, kp, kp0)

        h = 1e-6
        Vdot = (V(h) - V(-h)) / (2 * h)  # central difference: O(h^2) error, far below the 1e-6 tolerance
        assert Vdot == pytest.approx(-cp * float(s_p @ s_p), abs=1e-6)  # central difference, h=1e-6: error ~1e-10
        assert Vdot < 0
        # with the signs of (17) flipped, the cross terms C are doubled instead of cancelled
        cross = float(s_p @ (thrust_direction(q_r) * u_T)) * (1 / sig_p - 1 / s_hat_p) + float(
            s_p @ (sig_p0 - s_hat_p0)
        )
        Vdot_flipped = (V(h, -1.0) - V(-h, -1.0)) / (2 * h)
        assert Vdot_flipped == pytest.approx(
            -cp * float(s_p @ s_p) + 2 * cross, abs=1e-6
        )  # central difference, h=1e-6: error ~1e-10
        assert abs(cross) > 1e-3  # so that the check above discriminates


def test_inner_law_and_its_adaptation_decrease_Vq_on_a_frozen_instance():
    """(29) and (27) through InnerLoop: dVq/dt along (23) equals -c_q eps ||s_q||^2 (V in terms of
    s_breve = eps s_q), i.e. the literal eps^2 kappa reading is the Lyapunov-consistent one."""
    eps, lq, cq = CFG.gains.eps, CFG.gains.lambda_q, CFG.gains.c_q
    kq, kq0 = CFG.gains.kappa_q, CFG.gains.kappa_q0
    I = P.inertia
    sig_tau, sig_tau0 = np.array([0.9, 0.85, 0.95]), np.array([0.03, 0.02, 0.0])
    sig_q, sig_q0 = I / sig_tau, sig_tau0 / I  # sigma_q = I sigma_tau^-1, sigma_q0 = I^-1 sigma_tau0
    rng = np.random.default_rng(11)
    for _ in range(10):
        inner = InnerLoop(CFG)
        q, w, q_r = rng.normal(0, 0.02, 3), rng.normal(0, 0.1, 3), rng.normal(0, 0.02, 3)
        out = inner.step(0, q, w, _outer_sample(q_r))
        assert not out.saturated
        # first outer sample: q_r_dot = q_r_ddot = 0 (CHOICE), so e_omega = omega
        e_q, e_w = q - q_r, w
        s_q = lq / eps * e_q + e_w
        assert np.allclose(out.s_q, s_q, atol=1e-15)  # same arithmetic as the loop
        f_q = -np.cross(w, I * w) / I
        u_hand = I * (-(cq / eps) * s_q - (lq / eps) * e_w - f_q)  # sigma_hat_q(0) = I, sigma_hat_q0(0) = 0
        assert np.allclose(out.u_tau, u_hand, atol=1e-15)  # same arithmetic as the loop
        rate_q = (inner.state.sigma_q - out.sigma_q) / CFG.dt
        rate_q0 = (inner.state.sigma_q0 - out.sigma_q0) / CFG.dt
        assert np.allclose(rate_q, -(eps**2) * kq * s_q * out.u_tau / I, rtol=1e-6, atol=1e-15)  # dt division rounding
        s_dot = lq / eps * e_w + f_q + out.u_tau / sig_q + sig_q0  # (23) in standard time, q_r_ddot = 0

        def V(h, s=s_q, ds=s_dot, o=out, ra=rate_q, rb=rate_q0):
            return lyapunov_q(eps * (s + h * ds), o.sigma_q + h * ra, o.sigma_q0 + h * rb, sig_q, sig_q0, kq, kq0)

        h = 1e-7
        Vdot = (V(h) - V(-h)) / (2 * h)
        assert Vdot == pytest.approx(-cq * eps * float(s_q @ s_q), rel=1e-5, abs=1e-9)  # finite-difference rounding


def test_inner_law_eps_reading_switch():
    s, u, sig = np.array([0.1, -0.2, 0.3]), np.array([0.5, 0.5, -0.5]), np.array([0.04, 0.04, 0.06])
    lit_q, lit_q0 = inner_rates(s, u, sig, 0.2, 0.001, 5.0, literal=True)
    one_q, one_q0 = inner_rates(s, u, sig, 0.2, 0.001, 5.0, literal=False)
    assert np.allclose(lit_q, 0.2 * one_q) and np.allclose(
        lit_q0, 0.2 * one_q0
    )  # the two readings differ by exactly one factor eps
    assert np.allclose(lit_q0, 0.04 * 5.0 * s)  # eps^2 kappa_q0 = 0.2^2 * 5


def test_torque_saturation_is_radial():
    inner = InnerLoop(CFG)
    out = inner.step(0, np.array([0.3, -0.3, 0.1]), np.array([2.0, 1.0, 0.0]), _outer_sample(np.zeros(3)))
    assert out.saturated
    assert np.linalg.norm(out.u_tau) == pytest.approx(
        CFG.bounds.tau_max, rel=1e-15
    )  # scaling to the bound: rounding only
    assert np.allclose(
        out.u_tau / np.linalg.norm(out.u_tau), out.u_tau_raw / np.linalg.norm(out.u_tau_raw)
    )  # radial: the direction is kept up to rounding
    # the adaptive law uses the applied (saturated) torque
    rate_q = (inner.state.sigma_q - out.sigma_q) / CFG.dt
    expected = -(CFG.gains.eps**2) * CFG.gains.kappa_q * out.s_q * out.u_tau / out.sigma_q
    assert np.allclose(rate_q, expected, rtol=1e-6)  # (sigma + dt rate - sigma)/dt loses ~1e-6 relative


def test_reference_derivatives_are_backward_differences():
    h = CFG.outer_period
    a = np.array([0.3, -0.1, 0.02])
    hist = tuple((5 * i, a * (i * h) ** 2) for i in range(3))  # q_r = a t^2 at t = 0, h, 2h
    d, dd = reference_derivatives(hist, CFG.dt)
    assert np.allclose(d, a * 3 * h, atol=1e-14)  # (4h^2 - h^2) a / h
    assert np.allclose(dd, 2 * a, atol=1e-12)  # exact for a quadratic
    assert np.all(reference_derivatives(hist[:1], CFG.dt)[0] == 0)
    assert np.all(reference_derivatives(hist[:2], CFG.dt)[1] == 0)


def test_inner_loop_holds_derivatives_between_outer_samples():
    inner = InnerLoop(CFG)
    q, w = np.zeros(3), np.zeros(3)
    inner.step(0, q, w, _outer_sample([0.0, 0.0, 0.0], k=0))
    o1 = inner.step(5, q, w, _outer_sample([0.01, 0.0, 0.0], k=5))
    o2 = inner.step(6, q, w, _outer_sample([0.01, 0.0, 0.0], k=5))
    assert np.allclose(o1.q_r_dot, [0.1, 0, 0]) and np.array_equal(
        o1.q_r_dot, o2.q_r_dot
    )  # (0.01 - 0)/0.1 up to rounding
    with pytest.raises(ValueError):
        inner.step(6, q, w, _outer_sample([0, 0, 0], k=5))  # k must increase
    with pytest.raises(ValueError):
        inner.step(7, q, w, _outer_sample([0, 0, 0], k=10))  # outer sample from the future
