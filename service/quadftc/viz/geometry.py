"""Pure geometry of the 3D view: the one boundary between the simulation's conventions and viser's.

Conventions (viser's, written once): world frame +Z up, positions in metres, orientations as unit
quaternions in (w, x, y, z) order, body-to-world.

The simulation's attitude q = (phi, theta, psi) [rad] is a Z-Y-X Euler sequence: the body-to-world
rotation is R = Rz(psi) Ry(theta) Rx(phi), whose third column is the thrust direction r(q) of eq. (1)
(`[s(th)c(psi)c(phi) + s(psi)s(phi), s(th)s(psi)c(phi) - c(psi)s(phi), c(th)c(phi)]`). The telemetry's
`q_*` columns reach viser's quaternions through euler_zyx_to_wxyz (quadftc.control.geometry, shared
with the MCAP export) and nowhere else.

Rotor positions come from the allocation M of eq. (2), [T, tau_x, tau_y, tau_z] = M [T1..T4]: a rotor
at body position r_i = (x_i, y_i, 0) pushing with force (0, 0, T_i) exerts the torque
r_i x F_i = (y_i T_i, -x_i T_i, 0), so the roll row of M holds y_i and the pitch row holds -x_i:

    roll row  [0, -l, 0, l]  ->  y = (0, -l, 0, +l)
    pitch row [l, 0, -l, 0]  ->  x = (-l, 0, +l, 0)

i.e. a "+" layout with rotor 1 at -x, rotor 2 at -y, rotor 3 at +x and rotor 4 at +y. The yaw row
[-l, l, -l, l] gives each rotor's reaction-torque sign (1 and 3 negative, 2 and 4 positive).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from quadftc.control.geometry import euler_zyx_to_wxyz as euler_zyx_to_wxyz  # the one conversion, re-exported
from quadftc.types import FloatArray


def quat_rotate(wxyz: FloatArray, v: FloatArray) -> FloatArray:
    """Rotate vector(s) v by unit quaternion(s) wxyz (broadcasting over leading axes)."""
    wxyz = np.asarray(wxyz, dtype=float)
    v = np.asarray(v, dtype=float)
    w, u = wxyz[..., :1], wxyz[..., 1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def thrust_direction(q: FloatArray) -> FloatArray:
    """r(q) of eq. (1): the body z axis in the world frame, for q = (phi, theta, psi)."""
    phi, th, psi = np.moveaxis(np.asarray(q, dtype=float), -1, 0)
    return np.stack(
        [
            np.sin(th) * np.cos(psi) * np.cos(phi) + np.sin(psi) * np.sin(phi),
            np.sin(th) * np.sin(psi) * np.cos(phi) - np.cos(psi) * np.sin(phi),
            np.cos(th) * np.cos(phi),
        ],
        axis=-1,
    )


def rotor_positions(allocation: FloatArray) -> FloatArray:
    """Body-frame rotor positions (4, 3) [m] read from the allocation M (4, 4) of eq. (2).

    tau_x = sum y_i T_i and tau_y = -sum x_i T_i (see the module docstring), so
    x_i = -M[2, i] and y_i = M[1, i]; the rotors lie in the body's z = 0 plane.
    """
    m = np.asarray(allocation, dtype=float)
    if m.shape != (4, 4):
        raise ValueError(f"allocation must be 4x4, got shape {m.shape}")
    return np.stack([-m[2], m[1], np.zeros(4)], axis=-1)


def rotor_spin_signs(allocation: FloatArray) -> FloatArray:
    """Sign of each rotor's reaction torque about body z (the yaw row of M): +1 or -1, shape (4,)."""
    return np.sign(np.asarray(allocation, dtype=float)[3])


def polyline_segments(points: FloatArray) -> FloatArray:
    """Consecutive points (n, 3) as line segments (n - 1, 2, 3), viser's add_line_segments layout."""
    p = np.asarray(points, dtype=np.float32)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"points must have shape (n, 3), got {p.shape}")
    return np.stack([p[:-1], p[1:]], axis=1)


IndexArray = npt.NDArray[np.intp]  # row indices


def decimate_index(n: int, max_points: int) -> IndexArray:
    """Indices of at most `max_points` samples out of n, evenly strided, always keeping the last."""
    if n <= max_points:
        return np.arange(n)
    stride = int(np.ceil(n / max_points))
    idx = np.arange(0, n, stride)
    if idx[-1] != n - 1:
        idx = np.append(idx, n - 1)
    return idx


# Rotor health colours (RGB 0-255). A legend is shown in the view's GUI.
HEALTHY = np.array([46, 184, 92])
LOSS_HALF = np.array([240, 190, 40])  # 25 % loss
LOSS_FULL = np.array([220, 40, 40])  # >= 50 % loss
BIAS_UP = np.array([200, 60, 220])  # positive bias (over-thrust), e.g. the paper's +1 N
BIAS_DOWN = np.array([40, 120, 240])  # negative bias
BIAS_FULL_N = 1.0  # |bias| at which a rotor shows the full bias colour [N]


def rotor_colour(effectiveness: float, bias_n: float) -> tuple[int, int, int]:
    """Colour of one rotor's health: green healthy; green -> amber -> red with loss of effectiveness
    (red from 50 % loss); blended towards purple (+bias) or blue (-bias), fully at |bias| >= 1 N."""
    loss = float(np.clip(1.0 - effectiveness, 0.0, 1.0))
    s = min(loss / 0.5, 1.0)
    if s <= 0.5:
        base = HEALTHY + (LOSS_HALF - HEALTHY) * (s / 0.5)
    else:
        base = LOSS_HALF + (LOSS_FULL - LOSS_HALF) * ((s - 0.5) / 0.5)
    b = min(abs(float(bias_n)) / BIAS_FULL_N, 1.0)
    if b > 0.0:
        target = BIAS_UP if bias_n > 0 else BIAS_DOWN
        base = base + (target - base) * (0.85 * b)
    red, green, blue = (int(c) for c in np.rint(np.clip(base, 0, 255)))
    return red, green, blue
