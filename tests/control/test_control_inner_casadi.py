"""The inner loop as a CasADi function (the source of generated C) against InnerLoop, the Python
reference: interpreted and compiled to C, step for step along a flight with saturation."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from quadftc.codegen import compile_function
from quadftc.control.config import ControllerConfig
from quadftc.control.inner import InnerLoop
from quadftc.control.inner_casadi import inner_step_function


class _Outer:
    """The two fields InnerLoop reads of an outer sample."""

    def __init__(self, k: int, q_r, u_T: float):
        self.k, self.q_r, self.u_T = k, np.asarray(q_r, float), u_T


def _compare(cfg: ControllerConfig, fn, steps: int = 400) -> int:
    """Fly InnerLoop on made-up measurements and feed the function the same inputs; the number of
    saturated steps (so a test can ask that the saturation branch was taken)."""
    rng = np.random.default_rng(7)
    inner = InnerLoop(cfg)
    outer = None
    saturated = 0
    for k in range(steps):
        if k % cfg.N == 0:
            outer = _Outer(k, 0.2 * np.sin(0.05 * k + np.arange(3)), 25.0 + np.sin(0.1 * k))
        q = 0.3 * np.sin(0.03 * k + np.array([0.0, 1.0, 2.0])) + 0.01 * rng.standard_normal(3)
        omega = (1.0 if k < 200 else 40.0) * np.cos(0.07 * k + np.array([0.5, 1.5, 2.5]))  # large: saturates
        st = inner.state
        sample = inner.step(k, q, omega, outer)
        out = fn(q, omega, sample.q_r, sample.q_r_dot, sample.q_r_ddot, sample.u_T, st.sigma_q, st.sigma_q0)
        got = {name: np.array(v).ravel() for name, v in zip(fn.name_out(), out)}
        # the same formulas in the same order; CasADi may fuse a multiply-add differently, so
        # agreement to a few ulps of the magnitudes involved (tens of N) is what holds
        np.testing.assert_allclose(got["rotors"], sample.rotors, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(got["u_tau"], sample.u_tau, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(got["s_q"], sample.s_q, rtol=1e-12, atol=1e-12)
        assert bool(got["saturated"][0]) == sample.saturated
        np.testing.assert_allclose(got["sigma_q_next"], inner.state.sigma_q, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(got["sigma_q0_next"], inner.state.sigma_q0, rtol=1e-12, atol=1e-15)
        saturated += sample.saturated
    return saturated


@pytest.mark.parametrize("anti_windup", [False, True])
def test_interpreted_function_equals_inner_loop(anti_windup):
    cfg = replace(ControllerConfig.paper(), anti_windup=anti_windup)
    assert _compare(cfg, inner_step_function(cfg)) > 10


def test_generated_c_equals_inner_loop():
    cfg = ControllerConfig.paper()
    compiled, info = compile_function(inner_step_function(cfg))
    assert info.compiled, info  # real generated C, not the interpreted fallback
    assert _compare(cfg, compiled) > 10
