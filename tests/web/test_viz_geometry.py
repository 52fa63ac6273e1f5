"""The view's one conversion boundary: attitude, rotor layout, colours, event folding, chart data."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from quadftc.params import QuadrotorParams
from quadftc.sim.telemetry import COLUMNS, INDEX
from quadftc.viz.events import actuator_state, describe, label
from quadftc.viz.geometry import (
    decimate_index,
    euler_zyx_to_wxyz,
    polyline_segments,
    quat_rotate,
    rotor_colour,
    rotor_positions,
    rotor_spin_signs,
    thrust_direction,
)
from quadftc.viz.plots import CHARTS, MAX_POINTS, chart_data

angles = arrays(np.float64, st.integers(1, 8).map(lambda n: (n, 3)), elements=st.floats(-3.0, 3.0, allow_nan=False))


@settings(max_examples=60, deadline=None)
@given(angles)
def test_quaternion_turns_body_z_into_the_thrust_direction_of_eq1(q):
    wxyz = euler_zyx_to_wxyz(q)
    np.testing.assert_allclose(np.linalg.norm(wxyz, axis=-1), 1.0, atol=1e-12)
    body_z = quat_rotate(wxyz, np.array([0.0, 0.0, 1.0]))
    np.testing.assert_allclose(body_z, thrust_direction(q), atol=1e-12)


def test_quaternion_is_zyx_order():
    # yaw 90 deg alone turns body x into world y; pitch 90 deg alone turns body x into world -z
    x = np.array([1.0, 0.0, 0.0])
    np.testing.assert_allclose(quat_rotate(euler_zyx_to_wxyz([0, 0, np.pi / 2]), x), [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(quat_rotate(euler_zyx_to_wxyz([0, np.pi / 2, 0]), x), [0, 0, -1], atol=1e-12)
    # yaw then pitch (Rz Ry): body x -> Rz(Ry x) = Rz(0, 0, -1) = (0, 0, -1); body z -> Rz(1, 0, 0) = (0, 1, 0)
    q = euler_zyx_to_wxyz([0, np.pi / 2, np.pi / 2])
    np.testing.assert_allclose(quat_rotate(q, [0, 0, 1.0]), [0, 1, 0], atol=1e-12)


def test_rotor_positions_reproduce_the_allocation_torques():
    p = QuadrotorParams()
    r = rotor_positions(p.allocation)
    l = p.l
    np.testing.assert_allclose(r, [[-l, 0, 0], [0, -l, 0], [l, 0, 0], [0, l, 0]])
    # r_i x (0, 0, T_i) summed must equal the roll and pitch rows of M for any thrusts
    thrusts = np.array([1.0, 2.0, 3.0, 5.0])
    torque = np.cross(r, np.outer(thrusts, [0, 0, 1.0])).sum(axis=0)
    np.testing.assert_allclose(torque[:2], (p.allocation @ thrusts)[1:3])
    np.testing.assert_array_equal(rotor_spin_signs(p.allocation), [-1, 1, -1, 1])
    with pytest.raises(ValueError, match="4x4"):
        rotor_positions(np.eye(3))


def test_paper_fault_bias_maps_to_sigma_tau0_of_paper_notes():
    # +1 N on rotors 1 and 4 -> sigma_tau0 = [l, l, 0] (docs/paper-notes.md, eq. (5)): rotor 4 sits at +y, rotor 1 at -x
    p = QuadrotorParams()
    r = rotor_positions(p.allocation)
    tau = np.cross(r, np.outer([1.0, 0, 0, 1.0], [0, 0, 1.0])).sum(axis=0)
    np.testing.assert_allclose(tau[:2], [p.l, p.l])


def test_colours_distinguish_health():
    healthy = rotor_colour(1.0, 0.0)
    assert healthy == (46, 184, 92)
    assert rotor_colour(0.5, 0.0) == (220, 40, 40)  # >= 50 % loss is red
    amber = rotor_colour(0.75, 0.0)
    assert amber[0] > healthy[0] and amber != rotor_colour(0.5, 0.0)
    up, down = rotor_colour(1.0, 1.0), rotor_colour(1.0, -1.0)
    assert up[2] > healthy[2] and up[0] > healthy[0]  # purple-ish
    assert down[2] > up[2] - 40 and down[0] < up[0]  # blue-ish
    assert len({healthy, amber, up, down}) == 4


def test_polyline_and_decimation():
    pts = np.arange(12.0).reshape(4, 3)
    segs = polyline_segments(pts)
    assert segs.shape == (3, 2, 3)
    np.testing.assert_array_equal(segs[1], [pts[1], pts[2]])
    idx = decimate_index(1501, 600)
    assert len(idx) <= 601 and idx[0] == 0 and idx[-1] == 1500
    np.testing.assert_array_equal(decimate_index(5, 600), np.arange(5))


def _event(kind, k, **params):
    return {"kind": kind, "k": k, "t": k * 0.02, "params": params}


def test_actuator_state_folds_the_simulations_own_fault_logic():
    events = [
        _event("rotor_bias", 750, rotor=1, bias_n=1.0),
        _event("rotor_bias", 750, rotor=4, bias_n=1.0),
        _event("wrench", 750, sigma_T=0.9, sigma_tau=[0.9, 0.9, 0.9], sigma_T0=0.0, sigma_tau0=[0, 0, 0]),
        _event("rotor_loe", 1000, rotor=2, effectiveness=0.5),
        _event("gust", 900, peak_n=[2.0, 0, 0], duration_s=5.0, profile="one-minus-cos"),
        _event("clear", 1200),
        {"kind": "run_failed", "k": 1300, "t": 26.0, "params": {"reason": "x"}},
    ]
    before = actuator_state(events, 749)
    assert not before.wrench_faulted and np.all(before.effectiveness == 1) and np.all(before.bias == 0)
    at = actuator_state(events, 750)
    np.testing.assert_array_equal(at.bias, [1, 0, 0, 1])
    assert at.wrench_faulted and at.sigma_T == 0.9
    later = actuator_state(events, 1100)
    np.testing.assert_array_equal(later.effectiveness, [1, 0.5, 1, 1])
    cleared = actuator_state(events, 1250)
    assert cleared.key() == before.key()
    assert label(events[0]) == "rotor_bias: rotor 1 bias +1.00 N @ 15.00 s"
    assert describe(events[3]) == "rotor 2 effectiveness 0.50"
    assert "gust (2, 0, 0) N over 5 s" in describe(events[4])
    assert describe(events[6]) == "run failed: x"


def test_chart_data_decimates_fills_nan_and_counts_fallbacks():
    n = 1501
    rows = np.full((n, len(COLUMNS)), np.nan)
    rows[:, INDEX["t"]] = np.arange(n) * 0.02
    rows[:, INDEX["outer"]] = np.arange(n) % 5 == 0
    rows[:, INDEX["mpc_fallback"]] = 0.0
    rows[::50, INDEX["mpc_fallback"]] = 1.0
    rows[:, INDEX["mpc_solve_ms"]] = 2.0
    rows[10:, INDEX["sigma_p_hat"]] = 2.618
    charts = {c.key: c for c in CHARTS}
    t, hat, true = chart_data(charts["sigma_p"], rows)
    assert len(t) <= MAX_POINTS + 1 and t[-1] == pytest.approx(30.0)
    assert np.all(np.isfinite(hat)) and hat[0] == 2.618  # leading NaN filled backwards
    assert np.all(true == 0.0)  # an all-NaN series is drawn as zeros, not a broken scale
    t, _solve_ms, fallbacks = chart_data(charts["mpc"], rows)
    assert len(t) == 301 and fallbacks[-1] == 31  # rows 0, 50, ..., 1500 are outer rows with a fallback
    empty = chart_data(charts["err"], rows[:0])
    assert all(len(a) == 0 for a in empty)
