"""The MPC (18): feasibility, optimality against the Lemma-1 point, agreement of the fast
solver with IPOPT, the fallback path, and one built solver for every value of the bounds."""

import logging
from dataclasses import replace

import casadi as ca
import numpy as np
import pytest

from quadftc import codegen
from quadftc.codegen import SOLVERS
from quadftc.control.config import ControllerConfig
from quadftc.control.mpc import Interpreted, LyapunovMPC, MPCProblem

CFG = ControllerConfig.paper()
M = CFG.params.m


def _instances(n=12, scale=1.0, seed=5):
    """Errors and estimates like those met along the spiral (mm to cm errors, a few % of
    estimation error, the spiral's accelerations)."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        out.append(
            MPCProblem(
                e_p=rng.normal(0, 0.01 * scale, 3),
                e_v=rng.normal(0, 0.02 * scale, 3),
                sigma_p=M * (1 + rng.uniform(-0.02, 0.02)),
                sigma_p0=rng.normal(0, 0.05, 3),
                pdd=np.tile(rng.normal(0, 0.2, 3), (4, 1)) + rng.normal(0, 0.01, (4, 3)),
            )
        )
    return out


@pytest.fixture(scope="module")
def fast():
    return LyapunovMPC(CFG, SOLVERS)


@pytest.fixture(scope="module")
def ipopt():
    return LyapunovMPC(CFG.with_solver("ipopt"), SOLVERS)


def _z(sol):
    return np.concatenate([sol.q.reshape(-1), sol.u_T])


def test_lemma1_point_satisfies_contraction_with_equality(fast):
    for prob in _instances():
        prep = fast.prepare(prob)
        assert not prep.relaxed
        g = fast.constraints(prep.z_lemma, prob)
        # (18e) scaled by 1/||s_p||: equality up to rounding of a ~10 m/s^2 sum
        assert abs(g[-1]) < 1e-12
        assert np.all(g[:-1] <= CFG.bounds.q_bar**2)


def test_optimum_is_feasible_and_never_worse_than_lemma1(fast):
    for prob in _instances() + _instances(6, scale=20.0, seed=9):
        sol, warm = fast.solve(prob)
        st = sol.stats
        assert st.success and not st.fallback and warm is not None, st.reason
        z = _z(sol)
        prep = fast.prepare(prob)
        assert fast.violation(z, prep.pvec) <= CFG.mpc.feas_tol
        g = fast.constraints(z, prob)
        assert g[-1] <= 1e-9  # (18e): tolerance of the SQP's primal feasibility
        assert np.all(np.abs(sol.u_T - CFG.params.hover_thrust) <= CFG.bounds.uT_halfwidth + 1e-12)
        lemma_cost = fast.cost(prep.z_lemma, prob)
        assert st.cost <= lemma_cost + 1e-12  # the Lemma-1 point is feasible, so the optimum is no worse
        assert st.cost == pytest.approx(
            fast.cost(z, prob), rel=1e-12
        )  # the solver's cost and a re-evaluation: same function, rounding only
        assert 1 <= st.iterations <= CFG.mpc.max_iter


def test_fast_and_ipopt_agree(fast, ipopt):
    for prob in _instances(8):
        a, _ = fast.solve(prob)
        b, _ = ipopt.solve(prob)
        assert a.stats.success and b.stats.success
        # IPOPT stops at tol 1e-9 from the interior; the SQP at a KKT residual of 1e-9
        assert a.stats.cost == pytest.approx(b.stats.cost, rel=1e-6, abs=1e-10)
        assert np.allclose(_z(a), _z(b), atol=1e-5)  # 1e-9 KKT residuals; the optimum is well conditioned


def test_warm_start_from_shifted_solution(fast):
    probs = _instances(2)
    _, warm = fast.solve(probs[0])
    s1, _ = fast.solve(probs[1], warm)
    s1_cold, _ = fast.solve(probs[1])
    assert s1.stats.success
    assert s1.stats.cost == pytest.approx(s1_cold.stats.cost, rel=1e-8, abs=1e-12)  # same optimum either way


def test_large_errors_relax_the_contraction_and_stay_feasible(fast):
    prob = MPCProblem(np.array([2.0, -1.0, 3.0]), np.array([1.0, 0.5, -2.0]), M, np.zeros(3), np.zeros((4, 3)))
    prep = fast.prepare(prob)
    assert prep.relaxed  # the Lemma-1 thrust needs far more than T_bar
    assert abs(prep.u_proj - CFG.params.hover_thrust) == pytest.approx(
        CFG.bounds.uT_halfwidth
    )  # clipped exactly to the bound
    assert fast.violation(prep.z_lemma, prep.pvec) <= 1e-12  # the projected point is feasible by construction
    sol, _ = fast.solve(prob)
    assert sol.stats.relaxed
    z = _z(sol) if sol.stats.success else prep.z_lemma
    assert fast.violation(z, prep.pvec) <= CFG.mpc.feas_tol
    assert sol.stats.cost <= fast.cost(prep.z_lemma, prob) + 1e-12


@pytest.mark.parametrize(
    "mpc_cfg",
    [replace(CFG.mpc, force_fail=True), replace(CFG.mpc, max_iter=0, codegen=False)],
    ids=["force_fail", "max_iter=0"],
)
def test_fallback_is_used_and_counted(mpc_cfg):
    bad = LyapunovMPC(CFG.with_(mpc=mpc_cfg))
    prob = _instances(1)[0]
    sol, warm = bad.solve(prob)
    st = sol.stats
    assert st.fallback and not st.success and warm is None and st.reason
    prep = bad.prepare(prob)
    assert np.array_equal(sol.q[0], prep.q_proj) and sol.u_T[0] == prep.u_proj
    assert np.all(sol.q[1:] == 0) and np.all(sol.u_T[1:] == CFG.params.hover_thrust)
    assert st.cost == pytest.approx(bad.cost(prep.z_lemma, prob), rel=1e-12)  # the same cost function at the same point


def test_interpreted_solver_matches_compiled(fast):
    interp = LyapunovMPC(CFG.with_(mpc=replace(CFG.mpc, codegen=False)), SOLVERS)
    assert interp.build_info is not None and not interp.build_info.compiled
    assert fast.build_info is not None and fast.build_info.compiled, fast.build_info
    for prob in _instances(3):
        a, _ = fast.solve(prob)
        b, _ = interp.solve(prob)
        assert np.allclose(_z(a), _z(b), atol=1e-12, rtol=0)  # same arithmetic, up to compiler reordering


def test_compile_failure_falls_back_to_the_interpreted_function(monkeypatch, tmp_path, caplog):
    monkeypatch.setenv("CC", str(tmp_path / "no-such-compiler"))
    monkeypatch.setenv("QUADFTC_CACHE", str(tmp_path))
    x = ca.SX.sym("x")
    fn = ca.Function("quadftc_test_square", [x], [x * x])
    with caplog.at_level(logging.WARNING, logger="quadftc.codegen"):
        out, info = codegen.compile_function(fn)
    assert "C compilation failed" in caplog.text
    assert not info.compiled and info.note and out is fn
    assert float(out(3.0)) == 9.0


def test_solve_time_is_reported_but_not_used(fast):
    prob = _instances(1)[0]
    a, _ = fast.solve(prob)
    b, _ = fast.solve(prob)
    assert a.stats.solve_ms > 0
    assert np.array_equal(_z(a), _z(b)) and a.stats.cost == b.stats.cost  # deterministic


def test_one_built_solver_serves_every_bound():
    """The bounds are parameters of the generated solver: configurations that differ only in them
    share one build (one compiled library, one function, one nlpsol) and each solve keeps its own
    bounds, in agreement with IPOPT."""
    tight = CFG.with_(bounds=replace(CFG.bounds, T_bar=1.2, q_bar=0.3))
    a, b = LyapunovMPC(CFG, SOLVERS), LyapunovMPC(tight, SOLVERS)
    assert a.build_info.compiled and a.build_info.library == b.build_info.library
    assert a.built.sqp is b.built.sqp
    ia, ib = LyapunovMPC(CFG.with_solver("ipopt"), SOLVERS), LyapunovMPC(tight.with_solver("ipopt"), SOLVERS)
    assert ia.built.ipopt is ib.built.ipopt
    binds = []
    for prob in _instances(6, scale=10.0, seed=3):
        for mpc, ref, cfg in ((a, ia, CFG), (b, ib, tight)):
            sol, ipopt_sol = mpc.solve(prob)[0], ref.solve(prob)[0]
            assert sol.stats.success and ipopt_sol.stats.success, sol.stats.reason
            assert sol.stats.cost == pytest.approx(ipopt_sol.stats.cost, rel=1e-6, abs=1e-10)
            thrust = np.max(np.abs(sol.u_T - cfg.params.hover_thrust))
            assert thrust <= cfg.bounds.uT_halfwidth + 1e-12
            assert np.max(np.sum(sol.q**2, axis=1)) <= cfg.bounds.q_bar**2 + 1e-9
            if cfg is tight:
                binds.append(thrust > cfg.bounds.uT_halfwidth - 1e-6)
    assert any(binds)  # the tight box is active somewhere, so its values did reach the solver


def test_the_pure_default_builds_its_own_interpreted_solver():
    a, b = LyapunovMPC(CFG), LyapunovMPC(CFG, Interpreted())
    assert not a.build_info.compiled and a.built.sqp is not b.built.sqp
    prob = _instances(1)[0]
    assert np.array_equal(_z(a.solve(prob)[0]), _z(b.solve(prob)[0]))
