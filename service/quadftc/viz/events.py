"""Fault events as the view shows them: the actuator state they imply and a marker label (the
description itself is the API's, quadftc.api.event_text).

An event is the driver's record `{"kind", "k", "t", "params"}` (quadftc.sim.core): a fault
spec's fields without kind and at_s, taking effect from step k. The rotor health the view colours is
the fold of the step faults (rotor_loe, rotor_bias, wrench, clear) with k <= the displayed step,
computed with the simulation's own `quadftc.sim.faults.apply`, so the two cannot disagree.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadftc.api.event_text import describe, fault_spec, with_description
from quadftc.plant.interface import Faults
from quadftc.sim.faults import apply
from quadftc.sim.scenario import Gust
from quadftc.types import FloatArray

__all__ = ["ActuatorState", "actuator_state", "describe", "event_key", "fault_spec", "label"]


@dataclass(frozen=True)
class ActuatorState:
    """Per-rotor health and the wrench-level factors at one step (see Faults for the units)."""

    effectiveness: FloatArray  # (4,) in [0, 1]
    bias: FloatArray  # (4,) [N]
    sigma_T: float
    sigma_tau: FloatArray  # (3,)
    sigma_T0: float
    sigma_tau0: FloatArray  # (3,)

    @property
    def wrench_faulted(self) -> bool:
        return bool(
            self.sigma_T != 1.0
            or np.any(self.sigma_tau != 1.0)
            or self.sigma_T0 != 0.0
            or np.any(self.sigma_tau0 != 0.0)
        )

    def key(self) -> tuple:
        return (
            tuple(self.effectiveness),
            tuple(self.bias),
            self.sigma_T,
            tuple(self.sigma_tau),
            self.sigma_T0,
            tuple(self.sigma_tau0),
        )


def actuator_state(events: list[dict], k: int) -> ActuatorState:
    """The actuator state at step k after the step faults among `events` (in order of k, stable)."""
    faults = Faults()
    for event in sorted(events, key=lambda e: e["k"]):
        if event["k"] > k:
            break
        spec = fault_spec(event)
        if spec is None or isinstance(spec, Gust):
            continue
        faults = apply(faults, spec)
    return ActuatorState(
        faults.effectiveness.copy(),
        faults.bias.copy(),
        float(faults.sigma_T),
        faults.sigma_tau.copy(),
        float(faults.sigma_T0),
        faults.sigma_tau0.copy(),
    )


def label(event: dict) -> str:
    """The marker label: kind, rotor, magnitude and time, e.g. 'rotor_bias: rotor 1 bias +1.00 N @ 15.00 s'."""
    return f"{event.get('kind')}: {with_description(event)['description']} @ {float(event.get('t', 0.0)):.2f} s"


def event_key(event: dict) -> tuple:
    """Identity of an event record, so that a hook called twice for one event draws it once."""
    params = event.get("params") or {}
    return (event.get("kind"), int(event.get("k", -1)), repr(sorted(params.items())))
