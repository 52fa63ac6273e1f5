"""The inner loop of Section 4.3 as one CasADi function, the source a C code generator works from
(quadftc.codegen.compile_function compiles it; a controller FMU can link the same generated C).

`inner_step_function(cfg)` maps one inner step's inputs to its outputs with the formulas of
quadftc.control.inner (which stays the reference): the sliding error (28), the law (29) saturated
radially onto Omega_tau (6b), the allocation M^-1 of (2) and the sampled adaptive law (27) with
the estimate floor. The configuration (gains, bounds, kappa, Delta, Table 1) is folded in as
constants, so one function is built per configuration. The q^r differences of Remark 3 are the
caller's (they change only at outer steps), as in InnerLoop.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from quadftc.control.casadi_tunable import Tunable
from quadftc.control.config import ControllerConfig

INPUTS = ("q", "omega", "q_r", "q_r_dot", "q_r_ddot", "u_T", "sigma_q", "sigma_q0")
OUTPUTS = ("rotors", "u_tau", "s_q", "saturated", "sigma_q_next", "sigma_q0_next")


def inner_step_function(cfg: ControllerConfig, name: str = "quadftc_inner_step", tunable: bool = False) -> ca.Function:
    """(q, omega, q_r, q_r_dot, q_r_ddot, u_T, sigma_q, sigma_q0) -> (rotors (4), u_tau (3), s_q (3),
    saturated (1: 1.0 or 0.0), sigma_q_next (3), sigma_q0_next (3)) of one inner step. With
    `tunable`, a last input `config` (quadftc.control.casadi_tunable.Tunable) replaces the folded
    gains, bounds, inertia and arm length."""
    vec3 = {n: ca.SX.sym(n, 3) for n in INPUTS if n != "u_T"}
    u_T = ca.SX.sym("u_T")
    q, omega, q_r = vec3["q"], vec3["omega"], vec3["q_r"]
    q_r_dot, q_r_ddot, sigma_q, sigma_q0 = vec3["q_r_dot"], vec3["q_r_ddot"], vec3["sigma_q"], vec3["sigma_q0"]
    t, config = Tunable.symbols() if tunable else (Tunable.constants(cfg), None)

    eps, lq, cq = t.eps, t.lambda_q, t.c_q
    inertia = t.inertia if t.symbolic else ca.DM(t.inertia)
    e_q = q - q_r
    e_w = omega - q_r_dot
    s_q = (lq / eps) * e_q + e_w  # (28)
    f_q = -ca.cross(omega, inertia * omega) / inertia  # (23) with the nominal inertia
    u_raw = sigma_q * (-(cq / eps) * s_q - (lq / eps) * e_w - f_q - sigma_q0 + q_r_ddot)  # (29)
    tau_max = t.tau_max
    n = ca.sqrt(ca.dot(u_raw, u_raw))
    saturated = n > tau_max
    u_tau = ca.if_else(saturated, u_raw * (tau_max / n), u_raw)  # (6b), radial as in InnerLoop

    _, _, kq, kq0 = t.kappa
    scale = eps * eps if cfg.inner_adapt_literal else eps
    if t.symbolic:  # CHOICE: held while saturated
        hold = ca.if_else(ca.logic_and(t.anti_windup != 0.0, saturated), 0.0, 1.0)
    else:
        hold = ca.if_else(saturated, 0.0, 1.0) if t.anti_windup else 1.0
    rate_q = -scale * (kq * hold) * s_q * u_tau / sigma_q  # (27a)-(27c)
    rate_q0 = scale * (kq0 * hold) * s_q  # (27d)
    floor = cfg.estimate_floor * inertia if t.symbolic else ca.DM(cfg.estimate_floor * np.asarray(t.inertia))
    sigma_q_next = ca.fmax(sigma_q + cfg.dt * rate_q, floor)
    sigma_q0_next = sigma_q0 + cfg.dt * rate_q0

    rotors = t.mixer_inverse(cfg) @ ca.vertcat(u_T, u_tau)
    extra = [config] if config is not None else []
    return ca.Function(
        name,
        [q, omega, q_r, q_r_dot, q_r_ddot, u_T, sigma_q, sigma_q0, *extra],
        [rotors, u_tau, s_q, ca.if_else(saturated, 1.0, 0.0), sigma_q_next, sigma_q0_next],
        [*INPUTS, *(["config"] if extra else [])],
        list(OUTPUTS),
    )


def reference_derivatives_function(cfg: ControllerConfig, name: str = "quadftc_qr_derivatives") -> ca.Function:
    """(q_a, q_b, q_c, k_a, k_b, k_c, n) -> (q_r_dot, q_r_ddot): Remark 3's backward differences
    over the last n (<= 3) outer samples of q_r, oldest first and the newest in q_c (with n < 3 the
    missing oldest ones are ignored), as quadftc.control.inner.reference_derivatives."""
    qa, qb, qc = (ca.SX.sym(s, 3) for s in ("q_a", "q_b", "q_c"))
    ka, kb, kc, n = (ca.SX.sym(s) for s in ("k_a", "k_b", "k_c", "n"))
    dt = cfg.dt
    h1 = (kc - kb) * dt
    d1 = (qc - qb) / h1
    h0 = (kb - ka) * dt
    d0 = (qb - qa) / h0
    zero = ca.DM.zeros(3)
    q_r_dot = ca.if_else(n >= 2, d1, zero)
    q_r_ddot = ca.if_else(n >= 3, 2.0 * (d1 - d0) / (h0 + h1), zero)
    return ca.Function(
        name,
        [qa, qb, qc, ka, kb, kc, n],
        [q_r_dot, q_r_ddot],
        ["q_a", "q_b", "q_c", "k_a", "k_b", "k_c", "n"],
        ["q_r_dot", "q_r_ddot"],
    )
