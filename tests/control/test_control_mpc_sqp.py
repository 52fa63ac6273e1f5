"""The fast SQP evaluates lazily (a Hessian rung only when every earlier one failed, a line-search
candidate only when every longer step failed): what it picks must be, bit for bit, what evaluating
everything and taking the first accepted would pick."""

import casadi as ca
import numpy as np
import pytest

from quadftc.control.config import ControllerConfig
from quadftc.control.mpc import LyapunovMPC, MPCProblem, nlp_expressions, sqp
from quadftc.control.mpc.layout import Layout

CFG = ControllerConfig.paper()
LAY = Layout(CFG.mpc.Np)


@pytest.fixture(scope="module")
def point():
    """A start point of the SQP (the Lemma-1 point of an instance met along the spiral)."""
    m = CFG.params.m
    prob = MPCProblem(np.array([0.02, -0.01, 0.005]), np.array([0.03, 0.0, -0.02]), m, np.zeros(3), np.zeros((4, 3)))
    prep = LyapunovMPC(CFG).prepare(prob)
    return prep.z_lemma, prep.pvec


@pytest.fixture(scope="module")
def parts():
    z, p, lam_g = ca.SX.sym("z", LAY.nz), ca.SX.sym("p", LAY.n_p), ca.SX.sym("lam_g", LAY.ng)
    f, g = nlp_expressions(CFG, z, p)
    rungs = sqp._hessian_rungs(CFG, z, p, lam_g, f, g)
    return rungs, sqp._hessian_selector(rungs)


def _eager(rungs, z, p, lam_g):
    """(index of the first accepted rung, its matrix + 0): every rung evaluated, as if_else did."""
    h_ex, ok = rungs[0](z, p, lam_g)
    if ok:
        return 0, np.asarray(h_ex) + 0.0
    for i, rung in enumerate(rungs[1:-1], start=1):
        h, ok = rung(h_ex)
        if ok:
            return i, np.asarray(h) + 0.0
    return len(rungs) - 1, np.asarray(rungs[-1](z, p, lam_g)) + 0.0


def test_the_hessian_selector_picks_the_first_positive_definite_rung(parts, point):
    """Multipliers scaled so that the exact Hessian's least eigenvalue lies in each rung's band
    (exact: > 0; shift delta_i: in (-delta_i, -delta_{i-1}); Gauss-Newton: below -delta_last), so
    every rung is the one taken once."""
    rungs, select = parts
    z, p = point
    shifts = CFG.mpc.hessian_shifts
    targets = [1e-6] + [-np.sqrt(lo * hi) for lo, hi in zip((1e-6, *shifts[:-1]), shifts)] + [-10 * shifts[-1]]
    # the exact Hessian is affine in the multipliers, A + a B along one direction; its least
    # eigenvalue is concave in a, positive at 0 here and negative at 1: bisect a for each target
    direction = np.array([1.0, -0.7, 0.4, 2.0, -1.3])
    A = np.asarray(rungs[0](z, p, np.zeros(LAY.ng))[0])
    B = np.asarray(rungs[0](z, p, direction)[0]) - A

    def least(a):
        return np.linalg.eigvalsh(A + a * B)[0]

    assert least(0.0) > 0 > least(1.0)

    def multipliers(target):
        lo, hi = 0.0, 1.0
        for _ in range(80):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if least(mid) > target else (lo, mid)
        return lo * direction

    taken = []
    for target in targets:
        lam_g = multipliers(target)
        index, expected = _eager(rungs, z, p, lam_g)
        got = np.asarray(select(z, p, lam_g))
        assert got.tobytes() == expected.tobytes()  # the same bits, -0 entries as +0 included
        assert np.linalg.eigvalsh(got)[0] > 0  # what the QP gets is positive definite
        taken.append(index)
    assert taken == list(range(len(rungs)))  # each rung taken once: the laziness was exercised


def test_the_line_search_takes_the_first_acceptable_step(point):
    """Against the merit evaluated at every candidate, with the Armijo threshold phi0 put just
    above each candidate's merit in turn (that candidate or a longer one is taken) and below all
    (none is acceptable: the last is taken)."""
    z, p = point
    _, merit, _ = sqp._symbolic_parts(CFG, LAY)
    search = sqp._line_search(CFG.mpc, LAY, merit)
    steps = CFG.mpc.line_search_steps
    cands = [2.0**-k for k in range(steps)]
    rng = np.random.default_rng(2)
    nu, slope = 10.0, -1.0
    taken = set()
    for scale in (1e-2, 1.0):
        dz = rng.normal(0.0, scale, LAY.nz)
        phis = [float(f + nu * l1) for f, l1 in (merit(z + t * dz, p) for t in cands)]
        thresholds = [phi - 1e-4 * t * slope + 1e-9 * (1 + abs(phi)) for phi, t in zip(phis, cands)]
        for phi0 in [*thresholds, min(phis) - 1.0]:
            accepted = [t for t, phi in zip(cands, phis) if phi <= phi0 + 1e-4 * t * slope]
            expected = accepted[0] if accepted else cands[-1]
            t = float(search(z, p, dz, nu, phi0, slope))
            assert t == expected
            taken.add(t)
    assert {cands[0], cands[-1]} <= taken and len(taken) >= 3  # the first, the last and one between
