"""The fault-tolerance envelope of Section 6.2.1: how large a fault the controller tolerates.

Each sweep (an axis of studies.AXES, alone or inside the paper's fault, at one thrust bound T-bar)
flies a grid of magnitudes, grows the tolerated interval from its anchor (no extra fault, or the
paper's own 10 % loss), then bisects each edge between the last tolerated and the first
untolerated magnitude. Beside it stands the hover-feasibility interval: the magnitudes at which
hovering is possible at all with the inputs inside their bounds (a necessary condition that no
controller can beat; docs/paper-notes.md: L <= 7.2 % for T-bar = 2 N).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from quadftc.control.config import ControllerConfig
from quadftc.reproduce.studies import (
    AXES,
    AXIS,
    ENVELOPE_T_BAR_MARGIN,
    ENVELOPE_T_BARS,
    anchor,
    envelope_faults,
    envelope_name,
    envelope_run,
)
from quadftc.sim.faults import FaultSchedule
from quadftc.sim.verdict import Tolerance  # what "tolerated" means: the runs' own verdict
from quadftc.types import FloatArray

# --------------------------------------------------------------------------------------------
# Hover feasibility: a bound no controller can beat
# --------------------------------------------------------------------------------------------


def hover_inputs(
    axis: str, magnitude: float, combined: bool, cfg: ControllerConfig | None = None
) -> tuple[float, FloatArray]:
    """The commands (u_T [N], u_tau [N m]) that hold a level hover under the sweep point's fault,
    from the plant's fault model (quadftc/plant/interface.py Faults):
    T = sigma_T u_T + (M bias)_T + sigma_T0 = m g and tau = sigma_tau u_tau + (M bias)_tau +
    sigma_tau0 = 0 (omega = 0, so no gyroscopic term)."""
    cfg = cfg or ControllerConfig.paper()
    faults = FaultSchedule(envelope_faults(axis, magnitude, combined, at_s=0.0), cfg.dt).faults_at(0)
    if not np.all(np.asarray(faults.effectiveness) == 1.0):
        raise ValueError("hover_inputs: rotor-level loss of effectiveness is not modelled here")
    offset = cfg.params.allocation @ np.asarray(faults.bias, float)
    sigma_tau = np.asarray(faults.sigma_tau, float)
    if faults.sigma_T <= 0 or np.any(sigma_tau <= 0):
        return math.inf, np.full(3, math.inf)
    u_T = (cfg.params.hover_thrust - offset[0] - faults.sigma_T0) / faults.sigma_T
    u_tau = -(offset[1:] + np.asarray(faults.sigma_tau0, float)) / sigma_tau
    return float(u_T), u_tau


def hover_feasible(
    axis: str,
    magnitude: float,
    combined: bool,
    thrust_halfwidth: float,
    torque_max: float,
    cfg: ControllerConfig | None = None,
) -> bool:
    """|u_T - m g| <= thrust_halfwidth and ||u_tau|| <= torque_max at the hover of hover_inputs."""
    cfg = cfg or ControllerConfig.paper()
    u_T, u_tau = hover_inputs(axis, magnitude, combined, cfg)
    return abs(u_T - cfg.params.hover_thrust) <= thrust_halfwidth and float(np.linalg.norm(u_tau)) <= torque_max


def hover_interval(
    axis: str,
    combined: bool,
    thrust_halfwidth: float,
    torque_max: float,
    limits: tuple[float, float],
    cfg: ControllerConfig | None = None,
    tol: float = 1e-9,
) -> tuple[float, float] | None:
    """The hover-feasible magnitudes around the anchor, inside `limits`, by bisection (the set is
    an interval: linear in the thrust, convex in the torque). None if the anchor cannot hover."""
    cfg = cfg or ControllerConfig.paper()
    a = anchor(axis, combined)

    def ok(m: float) -> bool:
        return hover_feasible(axis, m, combined, thrust_halfwidth, torque_max, cfg)

    if not ok(a):
        return None

    def edge(far: float) -> float:
        if ok(far):
            return far
        good, bad = a, far
        while abs(bad - good) > tol:
            mid = 0.5 * (good + bad)
            good, bad = (mid, bad) if ok(mid) else (good, mid)
        return good

    return edge(limits[0]), edge(limits[1])


def min_thrust_bound(axis: str, magnitude: float, combined: bool, cfg: ControllerConfig | None = None) -> float:
    """The smallest |u_T - m g| range that lets the sweep point hover [N] (T-bar itself for the
    physical bound (3a); add the tightening sigma_T0_bar for the command set (6a))."""
    cfg = cfg or ControllerConfig.paper()
    return abs(hover_inputs(axis, magnitude, combined, cfg)[0] - cfg.params.hover_thrust)


def min_torque_bound(axis: str, magnitude: float, combined: bool, cfg: ControllerConfig | None = None) -> float:
    """The smallest ||u_tau|| range that lets the sweep point hover [N m]."""
    return float(np.linalg.norm(hover_inputs(axis, magnitude, combined, cfg)[1]))


# --------------------------------------------------------------------------------------------
# The sweep
# --------------------------------------------------------------------------------------------


@dataclass
class Point:
    magnitude: float
    run: str
    tolerated: bool
    reasons: list[str]
    peak_m: float | None
    last5_m: float | None
    relaxed_after: int | None
    fallbacks_after: int | None
    thrust_on_bound_frac_after: float | None


@dataclass
class Sweep:
    axis: str
    combined: bool
    T_bar: float
    grid: tuple[float, ...]
    points: dict[float, Point] = field(default_factory=dict)

    @property
    def key(self) -> str:
        return f"T={self.T_bar:g}/{'combined' if self.combined else 'alone'}/{self.axis}"

    def sorted_points(self) -> list[Point]:
        return [self.points[m] for m in sorted(self.points)]

    def interval(self) -> dict:
        """The tolerated interval grown from the anchor over the flown magnitudes.

        lo/hi: the outermost tolerated magnitudes connected to the anchor; lo_fail/hi_fail: the
        adjacent untolerated ones (None: the grid's end was tolerated); isolated: tolerated
        magnitudes beyond a failure (the envelope is then not an interval)."""
        pts = self.sorted_points()
        mags = [p.magnitude for p in pts]
        a = anchor(self.axis, self.combined)
        if a not in self.points:
            raise ValueError(f"{self.key}: the anchor {a} was not flown")
        i0 = mags.index(a)
        if not pts[i0].tolerated:
            return {
                "lo": None,
                "hi": None,
                "lo_fail": a,
                "hi_fail": a,
                "isolated": [p.magnitude for p in pts if p.tolerated],
            }
        i, j = i0, i0
        while i > 0 and pts[i - 1].tolerated:
            i -= 1
        while j < len(pts) - 1 and pts[j + 1].tolerated:
            j += 1
        isolated = [p.magnitude for k, p in enumerate(pts) if p.tolerated and not i <= k <= j]
        return {
            "lo": mags[i],
            "hi": mags[j],
            "lo_fail": mags[i - 1] if i > 0 else None,
            "hi_fail": mags[j + 1] if j < len(pts) - 1 else None,
            "isolated": isolated,
        }

    def refinements(self) -> list[float]:
        """The midpoints that halve each edge of the tolerated interval."""
        iv = self.interval()
        if iv["lo"] is None:
            return []
        mids = []
        for good, bad in ((iv["lo"], iv["lo_fail"]), (iv["hi"], iv["hi_fail"])):
            if bad is not None:
                mid = round(0.5 * (good + bad), 10)
                if mid not in self.points:
                    mids.append(mid)
        return mids


def make_sweeps(quick: bool) -> list[Sweep]:
    """Full: every axis, alone and inside the paper's fault, at each T-bar of ENVELOPE_T_BARS, and
    alone at ENVELOPE_T_BAR_MARGIN. Quick: alone only, at ENVELOPE_T_BARS, on coarse grids."""
    if quick:
        return [Sweep(a.key, False, tb, a.quick_grid) for tb in ENVELOPE_T_BARS for a in AXES]
    sweeps = [Sweep(a.key, c, tb, a.full_grid) for tb in ENVELOPE_T_BARS for c in (False, True) for a in AXES]
    return sweeps + [Sweep(a.key, False, ENVELOPE_T_BAR_MARGIN, a.full_grid) for a in AXES]


def sweep_runs(sweep: Sweep, magnitudes) -> list:
    return [envelope_run(sweep.axis, m, sweep.combined, sweep.T_bar) for m in magnitudes]


def record(sweep: Sweep, magnitudes, outcomes: dict, tolerance: Tolerance) -> None:
    for m in magnitudes:
        name = envelope_name(sweep.axis, m, sweep.combined, sweep.T_bar)
        o = outcomes[name]
        tolerated, reasons = tolerance.judge(o.status, o.metrics)
        sweep.points[m] = Point(
            m,
            name,
            tolerated,
            reasons,
            o.metrics.get("max_err_post_fault_m"),
            o.metrics.get("mean_err_last_5s_m"),
            o.extra.get("relaxed_after"),
            o.extra.get("fallbacks_after"),
            o.extra.get("thrust_on_bound_frac_after"),
        )


# Where hover_interval looks (wider than any grid, so a bound never reads as the grid's end).
HOVER_SEARCH = {"loe": (0.0, 0.999), "thrust": (-20.0, 20.0), "torque": (-20.0, 20.0)}  # inside the spec limits


def bounds_for(sweep: Sweep, cfg: ControllerConfig | None = None) -> dict:
    """Hover-feasibility intervals at T-bar (the physical bound (3a) as docs/paper-notes.md reads it) and at
    the tightened command set Omega_T = T-bar - sigma_T0_bar that the controller actually uses."""
    base = cfg or ControllerConfig.paper()
    b = base.bounds
    limits = HOVER_SEARCH[sweep.axis]
    physical = hover_interval(sweep.axis, sweep.combined, sweep.T_bar, b.tau_bar, limits, base)
    command = hover_interval(
        sweep.axis, sweep.combined, sweep.T_bar - b.sigma_T0_bar, b.tau_bar - b.sigma_tau0_bar, limits, base
    )
    return {"physical": physical, "command_set": command}


__all__ = [
    "AXIS",
    "Point",
    "Sweep",
    "Tolerance",
    "bounds_for",
    "hover_feasible",
    "hover_inputs",
    "hover_interval",
    "make_sweeps",
    "min_thrust_bound",
    "min_torque_bound",
    "record",
    "sweep_runs",
]
