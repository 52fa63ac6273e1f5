import numpy as np
import pytest

from quadftc.control.reference import Circle, FigureEight, Hover, PaperSpiral, Step, Waypoints

SMOOTH = [PaperSpiral(), Circle(), FigureEight(), Hover((1.0, 2.0, 3.0))]


def test_spiral_matches_the_paper_initial_state():
    p, v, _ = PaperSpiral().eval(0.0)
    assert np.allclose(p, [11.0, 0.0, 20.0], atol=1e-15)  # closed form at t = 0
    assert np.allclose(v, [0.0, 2.0, 0.0], atol=1e-15)  # closed form at t = 0
    p, v, a = PaperSpiral().eval(30.0)
    assert (
        np.allclose(p, 0.0, atol=1e-12) and np.allclose(v, 0.0, atol=1e-12) and np.allclose(a, 0.0, atol=1e-12)
    )  # s = 1 at t = T up to rounding
    p_late, _, _ = PaperSpiral().eval(40.0)
    assert np.allclose(p_late, 0.0, atol=1e-12)  # held at the base point


@pytest.mark.parametrize("ref", SMOOTH, ids=lambda r: type(r).__name__)
def test_derivatives_match_central_differences(ref):
    ts = np.linspace(0.3, 29.7, 37)
    h = 1e-5
    p_plus, v_plus, _ = ref.eval_many(ts + h)
    p_minus, v_minus, _ = ref.eval_many(ts - h)
    _, v, a = ref.eval_many(ts)
    # central differences are O(h^2) ~ 1e-10 accurate; rounding adds ~|p| eps / h ~ 1e-10
    assert np.max(np.abs((p_plus - p_minus) / (2 * h) - v)) < 1e-7
    assert np.max(np.abs((v_plus - v_minus) / (2 * h) - a)) < 1e-7


@pytest.mark.parametrize("ref", SMOOTH + [Step(), Waypoints()], ids=lambda r: type(r).__name__)
def test_eval_is_eval_many_on_one_sample(ref):
    ts = np.array([0.0, 0.7, 1.0, 4.99, 12.5])
    P, V, A = ref.eval_many(ts)
    assert P.shape == V.shape == A.shape == (5, 3)
    for i, t in enumerate(ts):
        p, v, a = ref.eval(float(t))
        assert p.shape == (3,)
        assert np.array_equal(p, P[i]) and np.array_equal(v, V[i]) and np.array_equal(a, A[i])


def test_waypoints_are_piecewise_linear():
    ref = Waypoints(points=((0, 0, 0), (2, 0, 0), (2, 4, 1)), times=(1.0, 3.0, 5.0))
    p, v, a = ref.eval_many(np.array([0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0]))
    assert np.allclose(
        p, [[0, 0, 0], [0, 0, 0], [1, 0, 0], [2, 0, 0], [2, 2, 0.5], [2, 4, 1], [2, 4, 1]]
    )  # exact linear interpolation up to rounding
    # piecewise-constant velocity, right-continuous at the knots; zero outside
    assert np.allclose(
        v, [[0, 0, 0], [1, 0, 0], [1, 0, 0], [0, 2, 0.5], [0, 2, 0.5], [0, 0, 0], [0, 0, 0]]
    )  # exact slopes up to rounding
    assert np.all(a == 0)
    with pytest.raises(ValueError):
        Waypoints(points=((0, 0, 0), (1, 0, 0)), times=(1.0, 1.0))


def test_step_and_hover():
    p, v, _ = Step((0, 0, 1), (1, 1, 1), 2.0).eval_many(np.array([1.99, 2.0]))
    assert np.array_equal(p, [[0, 0, 1], [1, 1, 1]]) and np.all(v == 0)
    assert np.array_equal(Hover((1, 2, 3)).eval(5.0)[0], [1.0, 2.0, 3.0])
