"""The sufficient stability conditions of Theorem 1 (Section 5.4) and the parameter-selection
steps of Section 6.1, as a function.

Reading of the garbled text (checked against (47), (51) and the Section 6 numbers):

    C = [[c_p, -alpha/2], [-alpha/2, c_q/eps]]
    (C1)  c_p c_q / eps > alpha^2 / 4                                   (C positive definite)
    (C2)  eps_step/Delta + Delta (gamma_p N + zeta (N-1) + gamma_q)
              <= 2 lambda_min(C) (rho_s - mu) - c_p eta (N-1) Delta

where eps_step is the desired convergence step size (the paper's second epsilon, 0.001) and eps
the singular-perturbation parameter. With Section 6's constants (C2) reads 3.155 <= 3.29.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from quadftc.control.config import ControllerConfig


@dataclass(frozen=True)
class StabilityConstants:
    """The Lipschitz-type constants and regions of Theorem 1; defaults are Section 6.1's."""

    rho_s: float = 0.4  # terminal region of the composite tracking error
    eps_step: float = 0.001  # desired decrease of V per inner step (the paper's second epsilon)
    mu: float = 0.06  # bias of (49) from the estimation errors
    alpha: float = 10.2  # (37), from T_bar, m g and lambda_q
    gamma_p: float = 22.99  # (38)
    zeta: float = 5.2  # (40)
    eta: float = 1.54  # (40)
    gamma_q: float = 19.52  # (47)


SECTION6 = StabilityConstants()
SECTION6_LAMBDA_Q = 1.0  # the lambda_q at which Section 6.1 computed alpha


def constants_for(cfg: ControllerConfig, base: StabilityConstants = SECTION6) -> StabilityConstants:
    """The constants of Theorem 1 for another configuration, as far as the paper lets one say:
    alpha of (37) has lambda_q alone in its denominator (its numerator holds T_bar and m g), so it
    scales as 1/lambda_q; the others come from the regions rho and Lipschitz constants of
    Section 6.1, whose formulas the paper does not print, and are kept."""
    return replace(base, alpha=base.alpha * SECTION6_LAMBDA_Q / cfg.gains.lambda_q)


@dataclass(frozen=True)
class StabilityResult:
    c1: bool  # (C1) holds
    c2: bool  # (C2) holds
    c1_lhs: float  # c_p c_q / eps
    c1_rhs: float  # alpha^2 / 4
    c2_lhs: float
    c2_rhs: float
    lambda_min_C: float
    eps_max: float  # largest eps for which (C1), (C2) hold at the given Delta (0 if none)
    dt_max: float  # largest Delta for which (C2) holds at the given eps (0 if none)
    dt_min: float  # smallest such Delta (the eps_step / Delta term forbids Delta -> 0)
    c_p_min: float  # smallest c_p (c_q / c_p kept fixed) for (C1), (C2) at the given Delta, eps

    @property
    def holds(self) -> bool:
        return self.c1 and self.c2


def _lambda_min(c_p: float, c_q: float, eps: float, alpha: float) -> float:
    a, d, b = c_p, c_q / eps, -alpha / 2.0
    return 0.5 * (a + d) - math.sqrt(0.25 * (a - d) ** 2 + b * b)


def _c2_terms(dt: float, N: int, eps: float, c_p: float, c_q: float, k: StabilityConstants) -> tuple[float, float]:
    lhs = k.eps_step / dt + dt * (k.gamma_p * N + k.zeta * (N - 1) + k.gamma_q)
    rhs = 2.0 * _lambda_min(c_p, c_q, eps, k.alpha) * (k.rho_s - k.mu) - c_p * k.eta * (N - 1) * dt
    return lhs, rhs


def _dt_quadratic(N: int, c_p: float, k: StabilityConstants) -> float:
    """A of (C2) read as A Delta^2 - B Delta + eps_step <= 0."""
    return k.gamma_p * N + k.zeta * (N - 1) + k.gamma_q + c_p * k.eta * (N - 1)


def _dt_range(lam: float, N: int, c_p: float, c1: bool, k: StabilityConstants) -> tuple[float, float]:
    """(dt_min, dt_max): the Delta range of (C2) at this eps, A Delta^2 - B Delta + eps_step <= 0
    ((0, 0) if none)."""
    A = _dt_quadratic(N, c_p, k)
    B = 2.0 * lam * (k.rho_s - k.mu)
    disc = B * B - 4.0 * A * k.eps_step
    if B > 0 and disc >= 0 and c1:
        return (B - math.sqrt(disc)) / (2.0 * A), (B + math.sqrt(disc)) / (2.0 * A)
    return 0.0, 0.0


def _eps_max(dt: float, N: int, c_p: float, c_q: float, k: StabilityConstants) -> float:
    """The largest eps at this Delta: lambda_min(C) >= lam_req, i.e.
    (c_p - lam_req)(c_q/eps - lam_req) >= alpha^2/4 (0 if none)."""
    margin = k.rho_s - k.mu
    if margin > 0:
        lam_req = (k.eps_step / dt + dt * _dt_quadratic(N, c_p, k)) / (2.0 * margin)
        if c_p > lam_req:
            return c_q / (lam_req + k.alpha**2 / (4.0 * (c_p - lam_req)))
    return 0.0


def _c_p_min(dt: float, N: int, eps: float, c_p: float, c_q: float, k: StabilityConstants) -> float:
    """The smallest c_p (ratio c_q / c_p fixed) for (C1), (C2), by bisection: g(c) = rhs - lhs is
    concave in c, negative near 0 (nan if none below 1e6)."""
    ratio = c_q / c_p
    c1_rhs = k.alpha**2 / 4.0

    def g(c: float) -> float:
        if c * c * ratio / eps <= c1_rhs:
            return -math.inf
        lhs, rhs = _c2_terms(dt, N, eps, c, c * ratio, k)
        return rhs - lhs

    hi = max(c_p, 1e-6)
    while g(hi) < 0 and hi < 1e6:
        hi *= 2.0
    if g(hi) < 0:
        return math.nan
    lo = 0.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if g(mid) >= 0:
            hi = mid
        else:
            lo = mid
    return hi


def stability_conditions(
    dt: float, N: int, eps: float, c_p: float, c_q: float, constants: StabilityConstants = SECTION6
) -> StabilityResult:
    """Evaluate (C1), (C2) and the admissible ranges of Section 6.1's steps 3-4."""
    if not (dt > 0 and eps > 0 and c_p > 0 and c_q > 0 and isinstance(N, int) and N >= 1):
        raise ValueError("stability_conditions: dt, eps, c_p, c_q must be positive and N a positive integer")
    k = constants
    c1_lhs, c1_rhs = c_p * c_q / eps, k.alpha**2 / 4.0
    c2_lhs, c2_rhs = _c2_terms(dt, N, eps, c_p, c_q, k)
    lam = _lambda_min(c_p, c_q, eps, k.alpha)
    dt_min, dt_max = _dt_range(lam, N, c_p, c1_lhs > c1_rhs, k)
    return StabilityResult(
        c1=c1_lhs > c1_rhs,
        c2=c2_lhs <= c2_rhs,
        c1_lhs=c1_lhs,
        c1_rhs=c1_rhs,
        c2_lhs=c2_lhs,
        c2_rhs=c2_rhs,
        lambda_min_C=lam,
        eps_max=_eps_max(dt, N, c_p, c_q, k),
        dt_max=dt_max,
        dt_min=dt_min,
        c_p_min=_c_p_min(dt, N, eps, c_p, c_q, k),
    )


def check_config(cfg: ControllerConfig, constants: StabilityConstants | None = None) -> StabilityResult:
    """(C1), (C2) for a controller configuration (its Delta, N, eps, c_p, c_q), with the given
    constants or, by default, `constants_for(cfg)` (Section 6.1's at the paper's lambda_q)."""
    g = cfg.gains
    k = constants if constants is not None else constants_for(cfg)
    return stability_conditions(cfg.dt, cfg.N, g.eps, g.c_p, g.c_q, k)
