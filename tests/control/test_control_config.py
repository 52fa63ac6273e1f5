import dataclasses
import math

import pytest

from quadftc.control.config import Bounds, ControllerConfig, Gains, MPCConfig
from quadftc.params import QuadrotorParams


def test_paper_values():
    cfg = ControllerConfig.paper()
    g = cfg.gains
    assert (g.lambda_p, g.lambda_q, g.kappa_p, g.kappa_p0, g.kappa_q, g.kappa_q0) == (0.5, 1.0, 0.1, 1.0, 0.001, 5.0)
    assert (g.eps, g.c_p, g.c_q, cfg.N, cfg.dt) == (0.2, 7.0, 7.0, 5, 0.02)
    m = cfg.mpc
    assert (m.Q, m.Rq, m.RT, m.Np, m.solver) == ((10, 10, 20), (10, 10, 10), 0.1, 4, "fast")
    b = cfg.bounds
    assert (b.T_bar, b.tau_bar, b.q_bar, b.sigma_T0_bar, b.sigma_tau0_bar) == (2.0, 2.0, math.pi / 6, 0.5, 0.0)
    assert cfg.params == QuadrotorParams()
    assert cfg.outer_period == pytest.approx(0.1, abs=1e-15)  # 5 * 0.02 in floating point
    assert cfg.sigma_p_init == cfg.params.m
    assert list(cfg.sigma_q_init) == [0.043467, 0.043467, 0.063267]
    assert b.uT_halfwidth == 1.5 and b.tau_max == 2.0


def test_variants_and_adaptation_switch():
    cfg = ControllerConfig.paper()
    off = cfg.with_(adapt=False)
    assert off.kappa == (0.0, 0.0, 0.0, 0.0)
    assert cfg.kappa == (0.1, 1.0, 0.001, 5.0)
    assert cfg.with_solver("ipopt").mpc.solver == "ipopt"
    assert dataclasses.replace(cfg, N=10).N == 10
    hash(cfg)  # frozen and hashable: usable as a cache key
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.dt = 0.01  # type: ignore[misc]


@pytest.mark.parametrize(
    "make",
    [
        lambda: Gains(eps=0.0),
        lambda: Gains(c_p=-1.0),
        lambda: Bounds(sigma_T0_bar=2.0),
        lambda: MPCConfig(Np=0),
        lambda: MPCConfig(solver="osqp"),
        lambda: MPCConfig(Q=(1.0, 2.0)),
        lambda: ControllerConfig(N=0),
        lambda: ControllerConfig(dt=-0.02),
    ],
)
def test_invalid_values_are_rejected(make):
    with pytest.raises(ValueError):
        make()
