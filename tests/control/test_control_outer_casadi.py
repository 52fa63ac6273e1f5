"""The outer loop's maths as CasADi functions (the source of the controller FMU's generated C)
against the Python reference, OuterLoop and LyapunovMPC: along a short flight of the outer loop
on made-up measurements, every function fed what the Python loop saw gives what it computed."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from quadftc.control.adaptive import outer_rates
from quadftc.control.config import ControllerConfig
from quadftc.control.inner import reference_derivatives
from quadftc.control.inner_casadi import reference_derivatives_function
from quadftc.control.mpc import MPCProblem
from quadftc.control.outer import OuterLoop
from quadftc.control.outer_casadi import (
    check_function,
    cost_function,
    outer_finish_function,
    outer_prepare_function,
    warm_shift_function,
)
from quadftc.control.reference import PaperSpiral
from quadftc.control.reference_casadi import spiral_function, spiral_horizon_function

# The same formulas in the same order; CasADi may order a sum or fuse a product differently, so a
# few ulps of the magnitudes involved (tens of N, metres) is what holds.
TOL = dict(rtol=1e-12, atol=1e-12)


def _vals(fn, *args):
    out = fn.call([np.asarray(a, float) for a in args])
    return {name: np.array(v).ravel() for name, v in zip(fn.name_out(), out, strict=True)}


@pytest.mark.parametrize("anti_windup", [False, True])
def test_outer_functions_equal_the_outer_loop(anti_windup):
    cfg = replace(ControllerConfig.paper(), anti_windup=anti_windup)
    ref = PaperSpiral()
    outer = OuterLoop(cfg, ref)
    mpc = outer.mpc
    prepare, shift, check = outer_prepare_function(cfg), warm_shift_function(cfg), check_function(cfg)
    finish, cost, horizon = outer_finish_function(cfg), cost_function(cfg), spiral_horizon_function(cfg, ref)
    rng = np.random.default_rng(3)
    relaxed_seen = 0
    for i in range(12):
        k = i * cfg.N
        t = k * cfg.dt
        pd, pd_dot, _ = ref.eval(t)
        # every third step far off the path: the Lemma-1 point breaks the bounds, (18e) relaxes
        far = 6.0 if i % 3 == 2 else 0.3
        p, v = pd + far * rng.standard_normal(3), pd_dot + 0.5 * rng.standard_normal(3)
        st = outer.state
        got_h = _vals(horizon, t)
        pds, pds_dot, pdds = ref.eval_many(t + np.arange(cfg.mpc.Np) * cfg.outer_period)
        np.testing.assert_allclose(got_h["pd"], pds[0], **TOL)
        np.testing.assert_allclose(got_h["pd_dot"], pds_dot[0], **TOL)
        np.testing.assert_allclose(got_h["pdd"], pdds.ravel(), **TOL)

        e_p, e_v = p - pds[0], v - pds_dot[0]
        prep = mpc.prepare(MPCProblem(e_p, e_v, st.sigma_p, st.sigma_p0, pdds))
        got = _vals(prepare, p, v, pds[0], pds_dot[0], pdds.ravel(), st.sigma_p, st.sigma_p0)
        np.testing.assert_allclose(got["pvec"], prep.pvec, **TOL)
        np.testing.assert_allclose(got["z_lemma"], prep.z_lemma, **TOL)
        assert bool(got["relaxed"][0]) == prep.relaxed
        relaxed_seen += prep.relaxed

        if st.warm is not None:  # the shifted warm start of the first attempt
            z0, lg0, lx0 = mpc._starts(prep, st.warm)[0]
            got_s = _vals(shift, st.warm.z, st.warm.lam_g, st.warm.lam_x)
            np.testing.assert_array_equal(got_s["z0"], z0)
            np.testing.assert_array_equal(got_s["lam_g0"], lg0)
            np.testing.assert_array_equal(got_s["lam_x0"], lx0)

        sample = outer.step(k, p, v)
        z = outer.state.warm.z if outer.state.warm is not None else prep.z_lemma
        got_c = _vals(check, z, prep.pvec)
        np.testing.assert_allclose(got_c["violation"], mpc.violation(z, prep.pvec), **TOL)
        np.testing.assert_allclose(got_c["contraction"], mpc.contraction(z, prep.pvec), **TOL)
        np.testing.assert_allclose(_vals(cost, z, prep.pvec)["f"], sample.stats.cost, rtol=1e-10, atol=1e-10)

        got_f = _vals(finish, z, sample.s_p, st.sigma_p, st.sigma_p0, float(prep.relaxed))
        np.testing.assert_allclose(got_f["q_r"], sample.q_r, **TOL)
        np.testing.assert_allclose(got_f["u_T"], sample.u_T, **TOL)
        np.testing.assert_allclose(got_f["sigma_p_next"], outer.state.sigma_p, **TOL)
        np.testing.assert_allclose(got_f["sigma_p0_next"], outer.state.sigma_p0, **TOL)
    assert relaxed_seen >= 2  # the relaxed branch was taken


def test_check_function_refuses_points_that_are_not_finite():
    cfg = ControllerConfig.paper()
    mpc = OuterLoop(cfg, PaperSpiral()).mpc
    prep = mpc.prepare(MPCProblem(np.ones(3), np.zeros(3), cfg.params.m, np.zeros(3), np.zeros((cfg.mpc.Np, 3))))
    z = prep.z_lemma.copy()
    z[2] = np.nan
    assert float(_vals(check_function(cfg), z, prep.pvec)["violation"][0]) == np.inf
    assert mpc.violation(z, prep.pvec) == np.inf


def test_finish_anti_windup_holds_the_estimates_when_relaxed():
    cfg = replace(ControllerConfig.paper(), anti_windup=True)
    z = np.zeros(4 * cfg.mpc.Np)
    z[3 * cfg.mpc.Np] = 30.0
    s_p = np.array([1.0, -2.0, 3.0])
    held = _vals(outer_finish_function(cfg), z, s_p, 2.5, np.ones(3), 1.0)
    assert float(held["sigma_p_next"][0]) == 2.5 and np.all(held["sigma_p0_next"] == 1.0)
    moved = _vals(outer_finish_function(cfg), z, s_p, 2.5, np.ones(3), 0.0)
    rate_p, rate_p0 = outer_rates(s_p, 30.0, z[:3], 2.5, cfg.gains.kappa_p, cfg.gains.kappa_p0)
    np.testing.assert_allclose(moved["sigma_p_next"], 2.5 + cfg.outer_period * rate_p, **TOL)
    np.testing.assert_allclose(moved["sigma_p0_next"], 1.0 + cfg.outer_period * rate_p0, **TOL)


def test_spiral_function_equals_the_paper_spiral_also_outside_its_time():
    ref = PaperSpiral()
    fn = spiral_function(ref)
    for t in (-1.0, 0.0, 0.37, 14.99, 29.98, 30.0, 31.5):
        got = _vals(fn, t)
        want = ref.eval_many(np.array([t]))
        for name, w in zip(("pd", "pd_dot", "pd_ddot"), want, strict=True):
            np.testing.assert_allclose(got[name], w[0], **TOL)


def test_reference_derivatives_function_equals_remark_3():
    cfg = ControllerConfig.paper()
    fn = reference_derivatives_function(cfg)
    qs = [np.array([0.1, -0.2, 0.05]), np.array([0.12, -0.15, 0.0]), np.array([0.2, -0.1, -0.03])]
    ks = [0, 5, 15]  # a missed sample: unequal spacing
    for n in (1, 2, 3):
        hist = tuple(zip(ks[3 - n :], qs[3 - n :], strict=True))
        want = reference_derivatives(hist, cfg.dt)
        pad = [qs[0]] * (3 - n) + qs[3 - n :]
        kpad = [ks[0]] * (3 - n) + ks[3 - n :]
        got = _vals(fn, *pad, *map(float, kpad), float(n))
        np.testing.assert_allclose(got["q_r_dot"], want[0], **TOL)
        np.testing.assert_allclose(got["q_r_ddot"], want[1], **TOL)


@pytest.mark.parametrize(
    "other",
    [
        ControllerConfig.tuned(),
        replace(
            ControllerConfig.paper(),
            adapt=False,
            gains=replace(ControllerConfig.paper().gains, c_p=5.0, c_q=9.0, eps=0.3),
            bounds=replace(ControllerConfig.paper().bounds, T_bar=3.0, tau_bar=1.0, q_bar=0.3, sigma_tau0_bar=0.2),
            params=replace(ControllerConfig.paper().params, Ixx=0.05, Izz=0.07),
        ),
    ],
    ids=["tuned", "other-bounds-inertia-no-adapt"],
)
def test_tunable_functions_given_a_configuration_equal_the_functions_folded_for_it(other):
    """A controller FMU's functions read the configuration from their `config` input: given
    another configuration's values (with the same NLP), they compute what that configuration's
    folded functions do."""
    from quadftc.control.casadi_tunable import Tunable
    from quadftc.control.inner_casadi import inner_step_function

    paper = ControllerConfig.paper()
    config = Tunable.values(other)
    rng = np.random.default_rng(5)
    Np = paper.mpc.Np
    pairs = [
        (outer_prepare_function(paper, tunable=True), outer_prepare_function(other), [3, 3, 3, 3, 3 * Np, 1, 3]),
        (check_function(paper, tunable=True), check_function(other), [4 * Np, 14 + 3 * Np + 3]),
        (outer_finish_function(paper, tunable=True), outer_finish_function(other), [4 * Np, 3, 1, 3, 1]),
        (inner_step_function(paper, tunable=True), inner_step_function(other), [3, 3, 3, 3, 3, 1, 3, 3]),
    ]
    for tunable_fn, folded_fn, sizes in pairs:
        assert tunable_fn.name_in()[-1] == "config"
        for trial in range(20):
            args = [rng.standard_normal(n) * (3.0 if trial % 2 else 0.3) for n in sizes]
            if folded_fn.name() in ("quadftc_outer_prepare", "quadftc_outer_finish"):
                args[5 if folded_fn.name() == "quadftc_outer_prepare" else 2] = np.array([2.6 + 0.1 * trial])
            if folded_fn.name() == "quadftc_outer_finish":
                args[4] = np.array([float(trial % 3 == 0)])  # relaxed, so the anti-windup branch is taken
            if folded_fn.name() == "quadftc_inner_step":
                args[5], args[6] = np.array([26.0]), 0.04 + 0.01 * np.abs(args[6])  # u_T, sigma_q > 0
            want = _vals(folded_fn, *args)
            got = _vals(tunable_fn, *args, config)
            for name in want:
                np.testing.assert_allclose(got[name], want[name], rtol=1e-12, atol=1e-12, err_msg=name)
