"""Fault schedule: from a list of fault specs to the plant's fault inputs at each step k.

Pure: no plant, no clock. A fault scheduled at t takes effect from step k = round(t / dt) on,
i.e. it acts over [k dt, (k+1) dt) and is first visible in the state at k + 1.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, replace

import numpy as np

from quadftc.params import INNER_PERIOD_S
from quadftc.plant.interface import Faults
from quadftc.sim.scenario import ClearFaults, FaultSpec, Gust, MassRate, RotorBias, RotorLoE, WrenchFault
from quadftc.types import FloatArray

# The fault kinds that only a plant with the matching inputs can take (see
# quadftc.plant.mapping.Binding.missing_disturbance_inputs), and how a user reads that input.
NEEDS_INPUT: dict[str, tuple[str, str]] = {
    "gust": ("wind", "wind inputs (wind_x, wind_y, wind_z)"),
    "mass_rate": ("mass_rate", "mass rate input (mass_rate)"),
}


def refusal(spec: FaultSpec, missing_inputs: Iterable[str], plant: str) -> str | None:
    """Why `spec` cannot be applied to a plant that lacks `missing_inputs`, or None if it can."""
    need = NEEDS_INPUT.get(spec.kind)
    if need is None or need[0] not in set(missing_inputs):
        return None
    return f"a {spec.kind} fault cannot be applied to plant {plant}: it has no {need[1]}"


def step_of(t: float, dt: float) -> int:
    """The integer step at which something scheduled at sim time t [s] happens."""
    return int(round(t / dt))


def at_first_free_step(spec: FaultSpec, seen_k: int, next_k: int, dt: float) -> FaultSpec:
    """`spec` as a run can fly it that has computed its steps before `next_k` and shown only those
    before `seen_k` (a real-time run computes ahead of its rows). A fault asked for a step in
    between takes effect at `next_k`, as one asked for "now": the steps computed cannot change, and
    the one asking has not seen them. One before `seen_k` lies in the past (ValueError)."""
    if spec.at_s is None:
        return spec
    k = step_of(spec.at_s, dt)
    _refuse_past(spec, k, seen_k, dt)
    return spec.model_copy(update={"at_s": None}) if k < next_k else spec


def _refuse_past(spec: FaultSpec, k: int, now_k: int, dt: float) -> None:
    """ValueError, in the user's terms, for a fault at step k before the run's step now_k."""
    if k < now_k:
        raise ValueError(f"fault at {spec.at_s} s lies in the past (the run is at {now_k * dt:.3f} s)")


def apply(faults: Faults, spec: FaultSpec) -> Faults:
    """The fault inputs after `spec` (not a gust: gusts are time-varying, see FaultSchedule)."""
    if isinstance(spec, RotorLoE):
        eff = faults.effectiveness.copy()
        eff[spec.rotor - 1] = spec.effectiveness
        return replace(faults, effectiveness=eff)
    if isinstance(spec, RotorBias):
        bias = faults.bias.copy()
        bias[spec.rotor - 1] = spec.bias_n
        return replace(faults, bias=bias)
    if isinstance(spec, WrenchFault):
        return replace(
            faults,
            sigma_T=spec.sigma_T,
            sigma_tau=np.array(spec.sigma_tau, float),
            sigma_T0=spec.sigma_T0,
            sigma_tau0=np.array(spec.sigma_tau0, float),
        )
    if isinstance(spec, MassRate):
        return replace(faults, mass_rate=spec.rate_kg_s)
    if isinstance(spec, ClearFaults):
        return Faults()
    raise TypeError(f"not a step fault: {spec!r}")


@dataclass(frozen=True)
class _Active:
    k: int
    spec: FaultSpec


def gust_force(spec: Gust, elapsed_s: float) -> FloatArray:
    """Wind force [N] of a gust `elapsed_s` after its start (zero outside the pulse)."""
    if elapsed_s < 0.0 or elapsed_s > spec.duration_s:
        return np.zeros(3)
    shape = 1.0 if spec.profile == "step" else 0.5 * (1.0 - math.cos(2.0 * math.pi * elapsed_s / spec.duration_s))
    return shape * np.asarray(spec.peak_n, float)


class FaultSchedule:
    """Fault inputs as a function of the step index; new faults can be added while a run flies."""

    def __init__(self, specs: Iterable[FaultSpec] = (), dt: float = INNER_PERIOD_S):
        self.dt = dt
        self._events: list[_Active] = []
        # (events started, events scheduled, a gust among the started, the faults then)
        self._cache: tuple[int, int, bool, Faults] | None = None
        for spec in specs:
            self.add(spec, now_k=0)

    def add(self, spec: FaultSpec, now_k: int) -> int:
        """Schedule `spec` (at its at_s, or at `now_k` if at_s is None); returns its step."""
        k = now_k if spec.at_s is None else step_of(spec.at_s, self.dt)
        _refuse_past(spec, k, now_k, self.dt)
        self._events.append(_Active(k, spec))
        self._events.sort(key=lambda e: e.k)  # stable: same-step faults keep their order
        return k

    def steps(self) -> list[int]:
        return [e.k for e in self._events]

    def faults_at(self, k: int) -> Faults:
        # Called every step: reuse the last answer while no new event has started and no gust
        # (the only time-varying fault) can be acting.
        started = sum(1 for e in self._events if e.k <= k)
        cached = self._cache
        if cached is not None and cached[0] == started and cached[1] == len(self._events) and not cached[2]:
            return cached[3]
        faults = self._fold(k)
        gusty = any(isinstance(e.spec, Gust) for e in self._events if e.k <= k)
        self._cache = (started, len(self._events), gusty, faults)
        return faults

    def _fold(self, k: int) -> Faults:
        faults = Faults()
        wind = np.zeros(3)
        for event in self._events:
            if event.k > k:
                break
            if isinstance(event.spec, Gust):
                wind = wind + gust_force(event.spec, (k - event.k) * self.dt)
            elif isinstance(event.spec, ClearFaults):
                faults, wind = Faults(), np.zeros(3)
            else:
                faults = apply(faults, event.spec)
        return replace(faults, wind=wind) if wind.any() else faults
