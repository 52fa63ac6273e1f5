"""Small numpy helpers shared by the loops: the thrust direction r(q) of eq. (1), the attitude as
a quaternion (for the 3D view and the MCAP export) and the Lemma-1 attitude (21)."""

from __future__ import annotations

import math

import numpy as np


def thrust_direction(q: np.ndarray) -> np.ndarray:
    """r(q) of (1a): the body z-axis in the inertial frame, q = (phi, theta, psi) [rad]."""
    phi, th, psi = float(q[0]), float(q[1]), float(q[2])
    sf, cf = math.sin(phi), math.cos(phi)
    st, ct = math.sin(th), math.cos(th)
    sp, cp = math.sin(psi), math.cos(psi)
    return np.array([st * cp * cf + sp * sf, st * sp * cf - cp * sf, ct * cf])


def euler_zyx_to_wxyz(q: np.ndarray) -> np.ndarray:
    """Body-to-world quaternions (w, x, y, z) of Z-Y-X Euler angles q = (phi, theta, psi) [rad].

    Accepts shape (3,) or (n, 3); returns (4,) or (n, 4), unit norm, w >= 0 not enforced.
    """
    q = np.asarray(q, dtype=float)
    half = 0.5 * q
    c, s = np.cos(half), np.sin(half)
    cr, cp, cy = c[..., 0], c[..., 1], c[..., 2]
    sr, sp, sy = s[..., 0], s[..., 1], s[..., 2]
    return np.stack(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ],
        axis=-1,
    )


def lemma1_attitude(u_p: np.ndarray, psi0: float) -> tuple[np.ndarray, float]:
    """(21a)-(21b) at the sampling instant: the attitude q0 whose thrust direction is u_p/||u_p||
    and the thrust u0_T = u_p^T r(q0), so that r(q0) u0_T = u_p exactly.

    CHOICE (docs/paper-notes.md): phi0 uses the exact inverse asin; the paper prints arctan, equal to
    third order. theta0 uses atan2 so that u_p3 <= 0 is handled too. u_p = 0 gives q0 = (0, 0, psi0)
    and u0_T = 0.
    """
    n = float(np.linalg.norm(u_p))
    if n == 0.0:
        return np.array([0.0, 0.0, psi0]), 0.0
    s, c = math.sin(psi0), math.cos(psi0)
    arg = (u_p[0] * s - u_p[1] * c) / n
    phi0 = math.asin(min(1.0, max(-1.0, arg)))  # (21a) CHOICE: exact asin
    theta0 = math.atan2(u_p[0] * c + u_p[1] * s, u_p[2])  # (21a)
    q0 = np.array([phi0, theta0, psi0])
    u0T = float(u_p @ thrust_direction(q0))  # (21b)
    return q0, u0T
