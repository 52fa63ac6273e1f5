"""From a scenario spec (the API's language) to the controller's frozen config and reference."""

from __future__ import annotations

import numpy as np

from quadftc.codegen import SOLVERS
from quadftc.control import reference as ref
from quadftc.control.config import ControllerConfig
from quadftc.control.controller import DualRate, DualRateController
from quadftc.control.pid import CascadedPID
from quadftc.sim.metrics import ConstraintLimits
from quadftc.sim.scenario import ReferenceSpec


def make_reference(spec: ReferenceSpec) -> ref.Reference:
    cx, cy, cz = spec.center
    c = (cx, cy, cz)
    if spec.kind == "paper-spiral":
        return ref.PaperSpiral()
    if spec.kind == "hover":
        return ref.Hover(p=c)
    if spec.kind == "step":
        return ref.Step(p0=c, p1=tuple(np.add(c, spec.step)), t_step=spec.step_time)
    if spec.kind == "circle":
        return ref.Circle(center=c, radius=spec.radius, omega=2 * np.pi / spec.period)
    if spec.kind == "figure-eight":
        return ref.FigureEight(center=c, a=spec.radius, b=spec.radius, omega=2 * np.pi / spec.period)
    if spec.kind == "waypoints":
        pts = np.asarray(spec.waypoints, float)
        legs = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        times = np.concatenate([[0.0], np.cumsum(np.maximum(legs, 1e-9) / spec.speed)])
        return ref.Waypoints(points=tuple(map(tuple, pts)), times=tuple(times))
    raise ValueError(f"unknown reference kind {spec.kind!r}")


def path_duration(reference: ref.Reference) -> float:
    """How long the reference takes to show its whole path [s]: to its end (spiral, waypoints,
    step) or over one period (circle, figure-eight); 0 for a hover."""
    if isinstance(reference, ref.PaperSpiral):
        return reference.T
    if isinstance(reference, ref.Waypoints):
        return reference.times[-1]
    if isinstance(reference, ref.Step):
        return reference.t_step
    if isinstance(reference, (ref.Circle, ref.FigureEight)):
        return 2 * np.pi / reference.omega
    return 0.0


def build_controller(cfg: ControllerConfig, reference: ref.Reference) -> DualRate:
    """The controller `cfg.kind` names: the paper's dual-rate MPC with the process's compiled,
    shared solvers, or the cascaded PID baseline."""
    if cfg.kind == "pid":
        return CascadedPID(cfg, reference)
    return DualRateController(cfg, reference, solvers=SOLVERS)


def constraint_limits(cfg: ControllerConfig) -> ConstraintLimits:
    """What a run is checked against: the controller's tightened command sets and its state set."""
    return ConstraintLimits(
        hover_thrust=cfg.params.hover_thrust,
        thrust=cfg.bounds.uT_halfwidth,
        torque=cfg.bounds.tau_max,
        attitude=cfg.bounds.q_bar,
    )
