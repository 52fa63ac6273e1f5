"""Closed loop on the numpy reference model (tests/control/simple_plant.py): the figures that
docs/paper-notes.md says a correct implementation shows, constraints at every sample, determinism and
the exact composition of the two loops. The integration tests repeat the figures on the FMU."""

import dataclasses

import numpy as np
import pytest
from tests.control.simple_plant import PAPER_FAULT, Fault, SimplePlant, fly

from quadftc.codegen import SOLVERS
from quadftc.control.config import ControllerConfig
from quadftc.control.controller import DualRateController, compose
from quadftc.control.inner import InnerLoop
from quadftc.control.outer import OuterLoop
from quadftc.control.reference import PaperSpiral

CFG = ControllerConfig.paper()
MG = CFG.params.hover_thrust


@pytest.fixture(scope="module")
def free():
    return fly(CFG)


@pytest.fixture(scope="module")
def faulty():
    return fly(CFG, fault=PAPER_FAULT)


@pytest.fixture(scope="module")
def faulty_no_adapt():
    return fly(CFG.with_(adapt=False), fault=PAPER_FAULT)


def _check_constraints(flight, faulty_after=None):
    b = CFG.bounds
    for s in flight.steps:
        # commands inside the tightened sets (6) and (4); 1e-9: the SQP's primal tolerance
        assert abs(s.u_T - MG) <= b.uT_halfwidth + 1e-9
        assert np.linalg.norm(s.u_tau) <= b.tau_max * (1 + 1e-12)
        assert np.linalg.norm(s.q_r) <= b.q_bar + 1e-9
    # the applied wrench inside (3) and the attitude inside (4) at every sample
    assert np.all(np.abs(flight.thrust - MG) <= b.T_bar)
    assert np.all(np.linalg.norm(flight.torque, axis=1) <= b.tau_bar)
    assert np.all(np.linalg.norm(flight.q, axis=1) <= b.q_bar)


def test_fault_free_tracking(free):
    stats = free.mpc_stats()
    assert len(stats) == 300  # one MPC solve per 0.1 s over 30 s
    assert sum(s.fallback for s in stats) == 0
    assert all(s.success for s in stats)
    # docs/paper-notes.md reports 2-3 mm; 5 mm leaves room for integrator and plant differences
    assert free.rmse() <= 5e-3
    _check_constraints(free)


def test_paper_fault_with_adaptation(faulty):
    stats = faulty.mpc_stats()
    assert sum(s.fallback for s in stats) == 0
    err, t = faulty.error, faulty.t
    before = err[t < 15.0]
    after = err[t >= 15.0]
    assert before.max() < 0.02  # still the fault-free flight (start-up transient included)
    peak = after.max()
    # docs/paper-notes.md: about 0.1 m a few seconds after the fault; 0.15 m leaves room for plant differences
    assert 0.03 < peak <= 0.15
    t_peak = t[t >= 15.0][np.argmax(after)]
    assert t_peak > 15.5  # the error builds up after the fault, it is not a jump
    late = err[t >= 27.0]
    assert late.max() < 0.75 * peak  # decaying: measured ~0.5 of the peak over the last 3 s
    _check_constraints(faulty)
    # the estimates move towards the fault: sigma_p = m / 0.9 > m and sigma_q0 picks up the bias torque
    last = faulty.steps[-1]
    assert last.sigma_p > CFG.params.m
    assert last.sigma_q0[0] > 0.1 and last.sigma_q0[1] > 0.1


def test_paper_fault_without_adaptation_does_not_recover(faulty, faulty_no_adapt):
    err, t = faulty_no_adapt.error, faulty_no_adapt.t
    late = err[t >= 25.0]
    # docs/paper-notes.md: settles near 0.19 m and does not recover
    assert late.min() > 0.15
    assert late[-1] >= 0.95 * late.max()
    assert late.min() > 2 * faulty.error[faulty.t >= 25.0].max()  # clearly worse than with adaptation
    last = faulty_no_adapt.steps[-1]
    assert last.sigma_p == CFG.params.m and np.all(last.sigma_q0 == 0)  # all kappa = 0
    assert sum(s.fallback for s in faulty_no_adapt.mpc_stats()) == 0


def _comparable(step):
    """A ControlStep without the measured solve time, as nested tuples."""
    d = dataclasses.asdict(step)
    d["mpc"].pop("solve_ms")
    return {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in d.items()}


def test_two_runs_are_identical():
    fault = Fault(t_start=2.0)
    a = fly(CFG, duration=4.0, fault=fault)
    b = fly(CFG, duration=4.0, fault=fault)
    assert np.array_equal(a.p, b.p) and np.array_equal(a.q, b.q)
    assert [_comparable(s) for s in a.steps] == [_comparable(s) for s in b.steps]


def test_composition_is_exactly_the_two_loops():
    """The outer and inner loops run apart (as two bus participants would) give bitwise the
    composed controller's numbers."""
    ref = PaperSpiral()
    ctrl = DualRateController(CFG, ref, solvers=SOLVERS)
    outer, inner = OuterLoop(CFG, ref, SOLVERS), InnerLoop(CFG)
    plant = SimplePlant(CFG.params, CFG.dt)
    plant.x = np.array([11.0, 0, 20, 0, 2, 0, 0, 0, 0, 0, 0, 0])
    latest = None
    for k in range(60):
        x = plant.x
        composed = ctrl.step(k, x[0:3], x[3:6], x[6:9], x[9:12], t=k * CFG.dt)
        if k % CFG.N == 0:
            latest = outer.step(k, x[0:3], x[3:6])
        separate = compose(latest, inner.step(k, x[6:9], x[9:12], latest), k % CFG.N == 0)
        assert _comparable(composed) == _comparable(separate)
        assert composed.outer_updated == (k % CFG.N == 0)
        plant.step(composed.rotors, k * CFG.dt, CFG.dt)


def test_scheduling_is_by_integer_step():
    ctrl = DualRateController(CFG)
    z = np.zeros(3)
    with pytest.raises(ValueError):
        ctrl.step(1, z, z, z, z)  # the first step must be an outer step
    ctrl.step(0, [11.0, 0, 20], [0, 2, 0], z, z)
    with pytest.raises(ValueError):
        ctrl.step(1, z, z, z, z, t=0.0201)  # t must be k * dt
    with pytest.raises(ValueError):
        ctrl.step(1.0, z, z, z, z)  # type: ignore[arg-type]  # no float steps
    with pytest.raises(ValueError):
        OuterLoop(CFG, PaperSpiral()).step(3, z, z)  # outer only at multiples of N
    ctrl.reset()
    assert ctrl.step(0, [11.0, 0, 20], [0, 2, 0], z, z).outer_updated


def test_ipopt_gives_the_same_flight():
    a = fly(CFG, duration=2.0)
    b = fly(CFG.with_solver("ipopt"), duration=2.0)
    assert all(s.success and s.solver == "ipopt" for s in b.mpc_stats())
    # both solve to 1e-9 KKT tolerances; the flights agree to well below a micrometre
    assert np.max(np.abs(a.p - b.p)) < 1e-6


def test_fallbacks_are_counted_in_flight():
    cfg = CFG.with_(mpc=dataclasses.replace(CFG.mpc, force_fail=True))
    flight = fly(cfg, duration=1.0)
    stats = flight.mpc_stats()
    assert len(stats) == 10 and all(s.fallback and not s.success for s in stats)
    # the Lemma-1 fallback alone still tracks over 1 s (it is what Lemma 1 guarantees feasible)
    assert flight.error.max() < 0.05


def test_anti_windup_option_for_large_initial_offsets():
    """10 m below the spiral, u_T sits at its bound for seconds. The paper's laws wind the
    estimates up (off by default: the paper scenario never saturates, so it is unchanged); the
    anti-windup CHOICE holds them while saturated and the flight converges."""
    literal = fly(CFG, p0=(11.0, 0.0, 10.0))
    held = fly(CFG.with_(anti_windup=True), p0=(11.0, 0.0, 10.0))
    assert max(s.sigma_p for s in literal.steps) > 2 * CFG.params.m  # wound up
    assert max(abs(s.sigma_p - CFG.params.m) for s in held.steps) < 0.05 * CFG.params.m
    assert held.error[held.t >= 25.0].max() < 0.01  # measured ~2 mm at 30 s
    assert literal.error[literal.t >= 25.0].max() > 0.1  # measured ~0.5 m at 30 s
    assert sum(s.fallback for s in held.mpc_stats()) == 0
