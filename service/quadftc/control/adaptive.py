"""The sampled-data adaptive laws (17) and (27), and the Lyapunov functions (14), (41) they make
decrease. Pure functions of numpy arrays; the loops hold the rates over their interval and step
the estimates explicitly: sigma_hat[k + n] = sigma_hat[k] + (n Delta) rate[k]."""

from __future__ import annotations

import numpy as np

from quadftc.control.geometry import thrust_direction


def outer_rates(
    s_p: np.ndarray, u_T: float, q_r: np.ndarray, sigma_p: float, kappa_p: float, kappa_p0: float
) -> tuple[float, np.ndarray]:
    """(17a) sigma_p_dot = -kappa_p sigma_p^-1 u_T s_p^T r(q^r), (17b) sigma_p0_dot = kappa_p0 s_p,
    all at the outer sampling instant ko (u_T, q^r the commands applied from ko)."""
    rate_p = -kappa_p / sigma_p * u_T * float(s_p @ thrust_direction(q_r))  # (17a)
    rate_p0 = kappa_p0 * s_p  # (17b)
    return rate_p, rate_p0


def inner_rates(
    s_q: np.ndarray,
    u_tau: np.ndarray,
    sigma_q: np.ndarray,
    eps: float,
    kappa_q: float,
    kappa_q0: float,
    literal: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """(27) with the fast-time error s_breve_q = eps s_q (22, 28):
        sigma_qi_dot = -eps kappa_q s_breve_qi u_tau_i / sigma_qi,   (27a-c)
        sigma_q0_dot =  eps kappa_q0 s_breve_q,                      (27d)
    i.e. an eps^2 kappa factor on s_q when read literally (CHOICE of docs/paper-notes.md, the default);
    literal=False uses a single eps. u_tau is the applied (saturated) command."""
    scale = eps * eps if literal else eps
    rate_q = -scale * kappa_q * s_q * u_tau / sigma_q  # (27a)-(27c)
    rate_q0 = scale * kappa_q0 * s_q  # (27d)
    return rate_q, rate_q0


def lyapunov_p(
    s_p: np.ndarray,
    sigma_p_hat: float,
    sigma_p0_hat: np.ndarray,
    sigma_p: float,
    sigma_p0: np.ndarray,
    kappa_p: float,
    kappa_p0: float,
) -> float:
    """(14) V_p = ||s_p||^2/2 + e_sigma_p^2 / (2 sigma_p kappa_p) + ||e_sigma_p0||^2 / (2 kappa_p0)."""
    e_p, e_p0 = sigma_p_hat - sigma_p, np.asarray(sigma_p0_hat) - np.asarray(sigma_p0)
    return 0.5 * float(s_p @ s_p) + e_p**2 / (2 * sigma_p * kappa_p) + float(e_p0 @ e_p0) / (2 * kappa_p0)


def lyapunov_q(
    s_breve_q: np.ndarray,
    sigma_q_hat: np.ndarray,
    sigma_q0_hat: np.ndarray,
    sigma_q: np.ndarray,
    sigma_q0: np.ndarray,
    kappa_q: float,
    kappa_q0: float,
) -> float:
    """(41) V_q = ||s_breve_q||^2/2 + sum_i e_sigma_qi^2 / (2 sigma_qi kappa_q) + ||e_sigma_q0||^2 / (2 kappa_q0)."""
    e_q = np.asarray(sigma_q_hat) - np.asarray(sigma_q)
    e_q0 = np.asarray(sigma_q0_hat) - np.asarray(sigma_q0)
    return (
        0.5 * float(s_breve_q @ s_breve_q)
        + float(np.sum(e_q**2 / (2 * np.asarray(sigma_q) * kappa_q)))
        + float(e_q0 @ e_q0) / (2 * kappa_q0)
    )
