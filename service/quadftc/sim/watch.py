"""What a run's engine watches for at every step: a lost vehicle (the run ends early) and inputs
saturating on their bounds (events in the run's event list). Pure: telemetry rows in, reasons and
event records out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from quadftc.control.config import ControllerConfig
from quadftc.control.reference import Reference
from quadftc.sim.metrics import ON_BOUND_REL
from quadftc.sim.scenario import LostWhen
from quadftc.sim.telemetry import INDEX, span
from quadftc.types import FloatArray

# The default ground: this far under the lowest point of the reference [m].
GROUND_BELOW_REFERENCE_M = 0.5
# A saturation episode ends once the input has been off its bound this long [s]: an MPC that
# touches the bound every other sample is one episode, not an event per sample.
SATURATION_GAP_S = 0.5

# Column indices, read from one plain list per row: the watch runs at every step, where numpy's
# per-call cost on a handful of scalars would outweigh the arithmetic many times.
_STATE = [i for name in ("p", "v", "q", "omega") for i in range(span(name).start, span(name).stop)]
_U_TAU = list(range(span("u_tau").start, span("u_tau").stop))
_Z, _ERR, _T, _K, _UT, _OUTER = INDEX["p_z"], INDEX["err"], INDEX["t"], INDEX["k"], INDEX["uT"], INDEX["outer"]


def lowest_point(reference: Reference, until_s: float, dt: float) -> float:
    """The reference's lowest height over [0, until_s] [m], sampled every step."""
    ts = np.arange(int(round(until_s / dt)) + 1) * dt
    return float(np.min(reference.eval_many(ts)[0][:, 2]))


def ground_height(lost_when: LostWhen, reference: Reference, until_s: float, dt: float) -> float:
    """The height under which the vehicle is lost [m]: the spec's, or GROUND_BELOW_REFERENCE_M under
    the reference's lowest point over [0, until_s] (its whole path: a short run of the spiral
    flies high, and its ground is still the one under the path's end)."""
    if lost_when.z_below_m is not None:
        return lost_when.z_below_m
    return lowest_point(reference, until_s, dt) - GROUND_BELOW_REFERENCE_M


def state_finite(p: FloatArray, v: FloatArray, q: FloatArray, omega: FloatArray) -> bool:
    return all(math.isfinite(x) for a in (p, v, q, omega) for x in a.tolist())


@dataclass
class _Episode:
    """One input's saturation: since when it sits on its bound, and when it last did."""

    name: str
    bound: float
    unit: str
    start_t: float | None = None
    last_on_t: float = -math.inf
    samples: int = 0  # samples since the start, up to the last one on the bound
    on: int = 0
    seen: int = 0  # samples since the start


class RunWatch:
    """Fed each telemetry row in order; says when the vehicle is lost and which saturation
    events happened at that row."""

    def __init__(self, lost_when: LostWhen, ground_z: float, cfg: ControllerConfig):
        self.err_bound = lost_when.err_above_m
        self.ground_z = ground_z
        self.hover_thrust = cfg.params.hover_thrust
        self._armed = False  # the error bound holds once the vehicle has been inside it
        self.thrust = _Episode("thrust", cfg.bounds.uT_halfwidth, "N")
        self.torque = _Episode("torque", cfg.bounds.tau_max, "N·m")

    def lost(self, row: FloatArray) -> str | None:
        """Why the vehicle of this row is lost, or None."""
        return self._lost(row.tolist())

    def saturation(self, row: FloatArray) -> list[dict[str, Any]]:
        """The saturation events of this row (see _saturation)."""
        return self._saturation(row.tolist())

    def observe(self, row: FloatArray) -> tuple[list[dict[str, Any]], str | None]:
        """A row's saturation events and why the vehicle is lost at it (None: it is not)."""
        values = row.tolist()
        return self._saturation(values), self._lost(values)

    def _lost(self, r: list[float]) -> str | None:
        t, err, z = r[_T], r[_ERR], r[_Z]
        if not all(math.isfinite(r[i]) for i in _STATE):
            return f"lost at {t:.2f} s: the state is no longer finite"
        if z < self.ground_z:
            return f"lost at {t:.2f} s: height {z:.3f} m is under the ground at {self.ground_z:.3f} m"
        if err <= self.err_bound:
            self._armed = True
        elif self._armed:
            return f"lost at {t:.2f} s: position error {err:.2f} m passed the {self.err_bound:g} m bound"
        return None

    def _saturation(self, r: list[float]) -> list[dict[str, Any]]:
        """An input reaching its bound, or leaving it for good (SATURATION_GAP_S off it). u_T is
        judged at outer samples (the rate it is set at), the torque at every inner sample."""
        events = []
        k, t = int(r[_K]), r[_T]
        if r[_OUTER] == 1.0:
            events += self._track(self.thrust, abs(r[_UT] - self.hover_thrust), k, t)
        events += self._track(self.torque, math.sqrt(sum(r[i] * r[i] for i in _U_TAU)), k, t)
        return events

    def _track(self, ep: _Episode, magnitude: float, k: int, t: float) -> list[dict[str, Any]]:
        on = magnitude >= ep.bound * (1.0 - ON_BOUND_REL)  # quadftc.sim.metrics.on_bound, on a scalar
        if ep.start_t is None:
            if not on:
                return []
            ep.start_t, ep.last_on_t, ep.seen, ep.samples, ep.on = t, t, 1, 1, 1
            params = {"input": ep.name, "bound": ep.bound, "unit": ep.unit}
            return [{"kind": "saturation_start", "k": k, "t": t, "params": params}]
        ep.seen += 1
        if on:
            ep.last_on_t, ep.samples, ep.on = t, ep.seen, ep.on + 1
            return []
        if t - ep.last_on_t < SATURATION_GAP_S:
            return []
        params = {
            "input": ep.name,
            "since_s": ep.start_t,
            "duration_s": ep.last_on_t - ep.start_t,
            "on_bound_frac": ep.on / ep.samples,  # of the samples from its start to its last one on the bound
        }
        ep.start_t = None
        return [{"kind": "saturation_end", "k": k, "t": t, "params": params}]
