"""The MPC's preparation as a CasADi function (the source of generated C) against
LyapunovMPC.prepare, the Python reference: interpreted and compiled to C, over problems that
take every branch (projection of the Lemma-1 attitude, thrust clamp, relaxation, s_p = 0)."""

from __future__ import annotations

import numpy as np
import pytest

from quadftc.codegen import compile_function
from quadftc.control.config import ControllerConfig
from quadftc.control.mpc import LyapunovMPC, MPCProblem
from quadftc.control.mpc.prepare_casadi import prepare_function


def _problems(cfg: ControllerConfig) -> list[MPCProblem]:
    rng = np.random.default_rng(3)
    Np = cfg.mpc.Np
    out = [MPCProblem(np.zeros(3), np.zeros(3), cfg.params.m, np.zeros(3), np.zeros((Np, 3)))]  # s_p = 0
    for scale in (0.01, 0.3, 3.0, 30.0):  # small errors to ones that saturate attitude and thrust
        for _ in range(10):
            out.append(
                MPCProblem(
                    scale * rng.standard_normal(3),
                    scale * rng.standard_normal(3),
                    cfg.params.m * (1 + 0.2 * rng.standard_normal()),
                    0.5 * rng.standard_normal(3),
                    0.1 * rng.standard_normal((Np, 3)),
                )
            )
    return out


@pytest.mark.parametrize("compiled", [False, True])
def test_prepare_function_equals_lyapunov_mpc_prepare(compiled):
    cfg = ControllerConfig.paper()
    mpc = LyapunovMPC(cfg)
    fn = prepare_function(cfg)
    if compiled:
        fn, info = compile_function(fn)
        assert info.compiled, info  # real generated C
    relaxed = 0
    problems = _problems(cfg)
    for prob in problems:
        ref = mpc.prepare(prob)
        pvec, z, rel, u_p = fn(prob.e_p, prob.e_v, prob.sigma_p, prob.sigma_p0, np.asarray(prob.pdd).ravel())
        # the same formulas in the same order; libm's and CasADi's trigonometry may differ in
        # the last bit, hence a few ulps
        np.testing.assert_allclose(np.array(pvec).ravel(), ref.pvec, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(np.array(z).ravel(), ref.z_lemma, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(np.array(u_p).ravel(), ref.u_p, rtol=1e-12, atol=1e-12)
        assert bool(float(rel)) == ref.relaxed
        relaxed += ref.relaxed
    assert 0 < relaxed < len(problems)  # both branches taken
