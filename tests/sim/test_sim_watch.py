"""The run watch: when a vehicle is lost, and saturation episodes, on hand-made telemetry rows."""

from __future__ import annotations

import math

import numpy as np

from quadftc.control.config import ControllerConfig
from quadftc.sim.scenario import LostWhen
from quadftc.sim.telemetry import COLUMNS, INDEX
from quadftc.sim.watch import SATURATION_GAP_S, RunWatch

CFG = ControllerConfig.paper()
DT = 0.02


def row(k: int, err: float = 0.0, z: float = 1.0, uT: float | None = None, tau: float = 0.0, outer: bool = True):
    r = np.zeros(len(COLUMNS))
    r[INDEX["k"]], r[INDEX["t"]], r[INDEX["err"]], r[INDEX["p_z"]] = k, k * DT, err, z
    r[INDEX["uT"]] = CFG.params.hover_thrust if uT is None else uT
    r[INDEX["u_tau_x"]], r[INDEX["outer"]] = tau, 1.0 if outer else 0.0
    return r


def test_the_error_bound_holds_once_the_vehicle_was_inside_it():
    w = RunWatch(LostWhen(err_above_m=5.0), ground_z=0.0, cfg=CFG)
    assert w.lost(row(0, err=5.2)) is None  # a far start closing in is not lost
    assert w.lost(row(1, err=4.9)) is None
    assert w.lost(row(2, err=5.01)) == "lost at 0.04 s: position error 5.01 m passed the 5 m bound"


def test_under_the_ground_and_a_state_no_longer_finite_are_lost():
    w = RunWatch(LostWhen(z_below_m=0.5), ground_z=0.5, cfg=CFG)
    assert w.lost(row(0, z=0.5)) is None  # on the ground is not under it
    assert "under the ground at 0.500 m" in w.lost(row(1, z=0.499))
    bad = row(2)
    bad[INDEX["omega_y"]] = math.nan
    assert w.lost(bad) == "lost at 0.04 s: the state is no longer finite"


def test_a_saturation_episode_is_one_start_and_one_end():
    w = RunWatch(LostWhen(), ground_z=0.0, cfg=CFG)
    top = CFG.params.hover_thrust + CFG.bounds.uT_halfwidth
    events = []
    gap = int(round(SATURATION_GAP_S / DT))
    for k in range(10):  # u_T on its bound at outer samples 0, 5; off it at 1..4 (inside the gap)
        events += w.saturation(row(k, uT=top if k in (0, 5) else CFG.params.hover_thrust))
    for k in range(10, 10 + gap + 1):
        events += w.saturation(row(k))
    assert [(e["kind"], e["k"]) for e in events] == [("saturation_start", 0), ("saturation_end", 5 + gap)]
    end = events[1]["params"]
    assert end["input"] == "thrust" and end["duration_s"] == 5 * DT and end["on_bound_frac"] == 2 / 6
    # the torque is judged at every inner sample, u_T only at outer ones
    assert w.saturation(row(100, uT=top, tau=CFG.bounds.tau_max, outer=False))[0]["params"]["input"] == "torque"
