import math

import pytest

from quadftc.control.config import ControllerConfig
from quadftc.control.stability import SECTION6, StabilityConstants, check_config, stability_conditions


def test_section6_values_satisfy_theorem1():
    r = check_config(ControllerConfig.paper())
    assert r.c1 and r.c2 and r.holds
    # C = [[7, -5.1], [-5.1, 35]]: lambda_min = 21 - sqrt(14^2 + 5.1^2) = 6.1
    assert r.lambda_min_C == pytest.approx(6.1, abs=1e-12)  # closed form, rounding of sqrt
    assert r.c1_lhs == pytest.approx(245.0) and r.c1_rhs == pytest.approx(10.2**2 / 4)  # products of the stated numbers
    # LHS = 0.001/0.02 + 0.02 (22.99*5 + 5.2*4 + 19.52) = 3.1554
    assert r.c2_lhs == pytest.approx(3.1554, abs=1e-12)  # sums of the stated numbers
    # RHS = 2*6.1*(0.4-0.06) - 7*1.54*4*0.02 = 3.2856
    assert r.c2_rhs == pytest.approx(3.2856, abs=1e-12)  # sums of the stated numbers
    # "c_p should be at least 7" (Section 6.1): the exact threshold is just below
    assert 6.5 < r.c_p_min < 7.0


def test_limits_are_where_the_conditions_become_tight():
    r = stability_conditions(0.02, 5, 0.2, 7.0, 7.0)
    at_dt = stability_conditions(r.dt_max, 5, 0.2, 7.0, 7.0)
    assert at_dt.c2_lhs == pytest.approx(at_dt.c2_rhs, abs=1e-12)  # dt_max is a root of the quadratic
    assert not stability_conditions(r.dt_max * 1.01, 5, 0.2, 7.0, 7.0).c2
    assert stability_conditions(r.dt_max * 0.99, 5, 0.2, 7.0, 7.0).c2
    at_eps = stability_conditions(0.02, 5, r.eps_max, 7.0, 7.0)
    assert at_eps.c2_lhs == pytest.approx(at_eps.c2_rhs, abs=1e-12)  # eps_max solves lambda_min(C) = required exactly
    assert not stability_conditions(0.02, 5, r.eps_max * 1.01, 7.0, 7.0).c2
    at_cp = stability_conditions(0.02, 5, 0.2, r.c_p_min, r.c_p_min)
    assert at_cp.c2_lhs == pytest.approx(at_cp.c2_rhs, abs=1e-9)  # c_p_min found by 200 bisection steps
    assert not stability_conditions(0.02, 5, 0.2, r.c_p_min * 0.99, r.c_p_min * 0.99).c2
    assert 0 < r.dt_min < 0.02 < r.dt_max


def test_conditions_fail_where_they_should():
    # (C1) fails with a tiny c_q: C indefinite
    r = stability_conditions(0.02, 5, 0.2, 0.1, 0.1)
    assert not r.c1 and not r.holds and r.lambda_min_C < 0
    # no admissible region when rho_s <= mu
    r = stability_conditions(0.02, 5, 0.2, 7.0, 7.0, StabilityConstants(rho_s=0.05))
    assert not r.c2 and r.eps_max == 0.0 and r.dt_max == 0.0
    assert math.isnan(r.c_p_min) or r.c_p_min > 7.0
    with pytest.raises(ValueError):
        stability_conditions(0.0, 5, 0.2, 7.0, 7.0)
    assert SECTION6.gamma_p == 22.99
