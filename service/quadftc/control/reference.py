"""Desired trajectories p_d(t) with analytic first and second derivatives.

Every reference is a frozen dataclass with

    eval(t)       -> (pd, pd_dot, pd_ddot), numpy arrays of shape (3,)   [m, m/s, m/s^2]
    eval_many(ts) -> (pd, pd_dot, pd_ddot), numpy arrays of shape (n, 3)

`eval` is `eval_many` on one sample, so both give bitwise the same numbers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike

Triple = tuple[np.ndarray, np.ndarray, np.ndarray]


@runtime_checkable
class Reference(Protocol):
    def eval(self, t: float) -> Triple: ...

    def eval_many(self, ts: np.ndarray) -> Triple: ...


def _vec3(value: ArrayLike, name: str) -> tuple[float, float, float]:
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be 3 finite numbers, got {value!r}")
    return (float(arr[0]), float(arr[1]), float(arr[2]))


class _Base:
    def eval(self, t: float) -> Triple:
        p, v, a = self.eval_many(np.array([float(t)]))
        return p[0], v[0], a[0]

    def eval_many(self, ts: np.ndarray) -> Triple:  # pragma: no cover - abstract
        raise NotImplementedError


@dataclass(frozen=True)
class PaperSpiral(_Base):
    """Section 6 reference (CHOICE of docs/paper-notes.md; the paper does not give it): a downward spiral

        pd = [R cos(W t), R sin(W t), Z],  R = R0 (1 - s),  Z = Z0 (1 - s),
        s = 10 tau^3 - 15 tau^4 + 6 tau^5,  tau = t / T,

    so that pd(0) = [11, 0, 20], pd_dot(0) = [0, R0 W, 0] = [0, 2, 0], and it ends at rest at the
    origin at t = T (held there afterwards).
    """

    R0: float = 11.0  # [m]
    Z0: float = 20.0  # [m]
    W: float = 2.0 / 11.0  # [rad/s]
    T: float = 30.0  # [s]

    def eval(self, t: float) -> Triple:
        # Scalar path of eval_many in plain floats: the loops call it every step, and numpy's
        # per-call overhead on 1-element arrays made it the largest cost of a whole flight.
        t = float(t)
        tau = min(max(t / self.T, 0.0), 1.0)
        inside = 0.0 < t < self.T
        s = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)
        sd = 30.0 * tau**2 * (1.0 - tau) ** 2 / self.T if inside else 0.0
        sdd = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau) / self.T**2 if inside else 0.0
        R, Rd, Rdd = self.R0 * (1.0 - s), -self.R0 * sd, -self.R0 * sdd
        W = self.W
        c, sn = math.cos(W * t), math.sin(W * t)
        p = np.array([R * c, R * sn, self.Z0 * (1.0 - s)])
        v = np.array([Rd * c - R * W * sn, Rd * sn + R * W * c, -self.Z0 * sd])
        a = np.array(
            [Rdd * c - 2.0 * Rd * W * sn - R * W**2 * c, Rdd * sn + 2.0 * Rd * W * c - R * W**2 * sn, -self.Z0 * sdd]
        )
        return p, v, a

    def eval_many(self, ts: np.ndarray) -> Triple:
        t = np.asarray(ts, dtype=float).reshape(-1)
        tau = np.clip(t / self.T, 0.0, 1.0)
        inside = (t > 0.0) & (t < self.T)
        s = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)
        sd = np.where(inside, 30.0 * tau**2 * (1.0 - tau) ** 2 / self.T, 0.0)
        sdd = np.where(inside, 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau) / self.T**2, 0.0)
        R, Rd, Rdd = self.R0 * (1.0 - s), -self.R0 * sd, -self.R0 * sdd
        c, sn, W = np.cos(self.W * t), np.sin(self.W * t), self.W
        p = np.stack([R * c, R * sn, self.Z0 * (1.0 - s)], axis=1)
        v = np.stack([Rd * c - R * W * sn, Rd * sn + R * W * c, -self.Z0 * sd], axis=1)
        a = np.stack(
            [
                Rdd * c - 2.0 * Rd * W * sn - R * W**2 * c,
                Rdd * sn + 2.0 * Rd * W * c - R * W**2 * sn,
                -self.Z0 * sdd,
            ],
            axis=1,
        )
        return p, v, a


@dataclass(frozen=True)
class Hover(_Base):
    """Hold a fixed point."""

    p: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        object.__setattr__(self, "p", _vec3(self.p, "Hover.p"))

    def eval(self, t: float) -> Triple:  # the loops call it every step: no tiling for one sample
        return np.array(self.p), np.zeros(3), np.zeros(3)

    def eval_many(self, ts: np.ndarray) -> Triple:
        t = np.asarray(ts, dtype=float).reshape(-1)
        p = np.tile(np.array(self.p), (t.size, 1))
        return p, np.zeros_like(p), np.zeros_like(p)


@dataclass(frozen=True)
class Step(_Base):
    """A set-point step from p0 to p1 at t_step (non-smooth: derivatives are zero, the jump is not
    differentiated)."""

    p0: tuple[float, float, float] = (0.0, 0.0, 0.0)
    p1: tuple[float, float, float] = (1.0, 0.0, 0.0)
    t_step: float = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "p0", _vec3(self.p0, "Step.p0"))
        object.__setattr__(self, "p1", _vec3(self.p1, "Step.p1"))

    def eval(self, t: float) -> Triple:  # the loops call it every step
        return np.array(self.p1 if float(t) >= self.t_step else self.p0), np.zeros(3), np.zeros(3)

    def eval_many(self, ts: np.ndarray) -> Triple:
        t = np.asarray(ts, dtype=float).reshape(-1)
        after = (t >= self.t_step)[:, None]
        p = np.where(after, np.array(self.p1), np.array(self.p0))
        return p, np.zeros_like(p), np.zeros_like(p)


@dataclass(frozen=True)
class Circle(_Base):
    """A horizontal circle: pd = center + radius [cos(w t + phase), sin(w t + phase), 0]."""

    center: tuple[float, float, float] = (0.0, 0.0, 5.0)
    radius: float = 2.0  # [m]
    omega: float = 0.5  # [rad/s]
    phase: float = 0.0  # [rad]

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _vec3(self.center, "Circle.center"))

    def eval_many(self, ts: np.ndarray) -> Triple:
        t = np.asarray(ts, dtype=float).reshape(-1)
        th = self.omega * t + self.phase
        c, s, r, w = np.cos(th), np.sin(th), self.radius, self.omega
        z = np.zeros_like(t)
        p = np.array(self.center) + np.stack([r * c, r * s, z], axis=1)
        v = np.stack([-r * w * s, r * w * c, z], axis=1)
        a = np.stack([-r * w**2 * c, -r * w**2 * s, z], axis=1)
        return p, v, a


@dataclass(frozen=True)
class FigureEight(_Base):
    """A horizontal figure-eight (Gerono lemniscate):
    pd = center + [a sin(w t), b sin(w t) cos(w t), 0]."""

    center: tuple[float, float, float] = (0.0, 0.0, 5.0)
    a: float = 3.0  # [m]
    b: float = 3.0  # [m]
    omega: float = 0.4  # [rad/s]

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _vec3(self.center, "FigureEight.center"))

    def eval_many(self, ts: np.ndarray) -> Triple:
        t = np.asarray(ts, dtype=float).reshape(-1)
        w = self.omega
        s1, c1 = np.sin(w * t), np.cos(w * t)
        s2, c2 = np.sin(2 * w * t), np.cos(2 * w * t)
        z = np.zeros_like(t)
        # b sin cos = (b/2) sin(2 w t)
        p = np.array(self.center) + np.stack([self.a * s1, 0.5 * self.b * s2, z], axis=1)
        v = np.stack([self.a * w * c1, self.b * w * c2, z], axis=1)
        a = np.stack([-self.a * w**2 * s1, -2.0 * self.b * w**2 * s2, z], axis=1)
        return p, v, a


@dataclass(frozen=True)
class Waypoints(_Base):
    """Piecewise-linear through `points` reached at `times` (strictly increasing), held before the
    first and after the last. Non-smooth: the velocity is piecewise constant (right-continuous at
    a knot: the next segment's), the acceleration is zero (the impulses at the knots are not
    represented)."""

    points: tuple[tuple[float, float, float], ...] = ((0.0, 0.0, 0.0), (1.0, 0.0, 1.0))
    times: tuple[float, ...] = (0.0, 5.0)

    def __post_init__(self) -> None:
        pts = tuple(_vec3(p, "Waypoints.points[i]") for p in self.points)
        times = tuple(float(t) for t in self.times)
        if len(pts) < 1 or len(pts) != len(times):
            raise ValueError("Waypoints: points and times must be non-empty and of the same length")
        if any(b <= a for a, b in zip(times, times[1:])):
            raise ValueError("Waypoints: times must be strictly increasing")
        object.__setattr__(self, "points", pts)
        object.__setattr__(self, "times", times)

    def eval_many(self, ts: np.ndarray) -> Triple:
        t = np.asarray(ts, dtype=float).reshape(-1)
        P = np.array(self.points)
        T = np.array(self.times)
        if len(T) == 1:
            p = np.tile(P[0], (t.size, 1))
            return p, np.zeros_like(p), np.zeros_like(p)
        seg = np.clip(np.searchsorted(T, t, side="right") - 1, 0, len(T) - 2)
        t0, t1 = T[seg], T[seg + 1]
        slope = (P[seg + 1] - P[seg]) / (t1 - t0)[:, None]
        inside = ((t >= T[0]) & (t < T[-1]))[:, None]
        tc = np.clip(t, T[0], T[-1])
        p = P[seg] + slope * (tc - t0)[:, None]
        v = np.where(inside, slope, 0.0)
        return p, v, np.zeros_like(p)
