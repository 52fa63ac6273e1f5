"""The Section 6 scenarios of docs/paper-notes.md as named presets."""

from __future__ import annotations

from quadftc.params import QuadrotorParams
from quadftc.sim.scenario import (
    ControllerOverrides,
    FaultSpec,
    Gust,
    InitialSpec,
    MassRate,
    ReferenceSpec,
    RotorBias,
    ScenarioSpec,
    WrenchFault,
)

PAPER_FAULT_S = 15.0


def paper_fault_events(at_s: float = PAPER_FAULT_S) -> list[FaultSpec]:
    """Section 6.2.1: +1 N on rotors 1 and 4 and a 10 % loss on all forces and torques."""
    return [
        RotorBias(rotor=1, bias_n=1.0, at_s=at_s),
        RotorBias(rotor=4, bias_n=1.0, at_s=at_s),
        WrenchFault(sigma_T=0.9, sigma_tau=[0.9, 0.9, 0.9], at_s=at_s),
    ]


def _presets() -> dict[str, ScenarioSpec]:
    m = QuadrotorParams().m
    start = InitialSpec()  # the paper's start (Section 6.2), as printed: its presets keep it
    waypoints = [
        [11.0, 0.0, 20.0],
        [6.0, 6.0, 15.0],
        [0.0, 6.0, 10.0],
        [-4.0, 0.0, 6.0],
        [0.0, -4.0, 2.0],
        [0.0, 0.0, 0.0],
    ]
    specs = [
        ScenarioSpec(name="paper-nominal", description="Section 6.2: the spiral, fault-free", initial=start),
        ScenarioSpec(
            name="paper-fault",
            description="Section 6.2.1: fault at 15 s (+1 N on rotors 1 and 4, 10 % loss of effectiveness)",
            faults=paper_fault_events(),
            initial=start,
        ),
        ScenarioSpec(
            name="paper-fault-noadapt",
            description="Section 6.2.1 comparison: the same fault, adaptation off",
            faults=paper_fault_events(),
            controller=ControllerOverrides(adapt=False),
            initial=start,
        ),
        ScenarioSpec(
            name="paper-fault-tuned",
            description="Section 6.2.1's fault flown by the tuned profile (the paper's laws, other gains)",
            faults=paper_fault_events(),
            controller=ControllerOverrides(profile="tuned"),
        ),
        ScenarioSpec(
            name="paper-nominal-tuned",
            description="The fault-free spiral flown by the tuned profile",
            controller=ControllerOverrides(profile="tuned"),
        ),
        ScenarioSpec(
            name="far-start",
            description="Section 6.2.2: start far from the path (region of convergence)",
            initial=InitialSpec(p=[14.0, -3.0, 17.0], v=[0.0, 0.0, 0.0]),
        ),
        ScenarioSpec(
            name="waypoints",
            description="Section 6.2.2: a non-smooth, piecewise-linear reference",
            reference=ReferenceSpec(kind="waypoints", waypoints=waypoints, speed=1.2),
            initial=InitialSpec(p=[11.0, 0.0, 20.0], v=[0.0, 0.0, 0.0]),
            duration_s=40.0,
        ),
        ScenarioSpec(
            name="gust",
            description="Section 6.2.3: a 2 N wind gust (1 - cos pulse) over 15-20 s",
            faults=[Gust(peak_n=[2.0, 0.0, 0.0], duration_s=5.0, at_s=15.0)],
            initial=start,
        ),
        ScenarioSpec(
            name="mass-drop",
            description="Section 6.2.4: mass falling by 5 % over the 30 s flight, inertia scaled",
            faults=[MassRate(rate_kg_s=-0.05 * m / 30.0, at_s=0.0)],
            initial=start,
        ),
        ScenarioSpec(
            name="hover",
            description="Hover at 1 m from the ground, fault-free",
            reference=ReferenceSpec(kind="hover", center=[0.0, 0.0, 1.0]),
            initial=InitialSpec(p=[0.0, 0.0, 1.0], v=[0.0, 0.0, 0.0]),
            duration_s=10.0,
        ),
    ]
    return {s.name: s for s in specs}


PRESETS: dict[str, ScenarioSpec] = _presets()


def preset(name: str) -> ScenarioSpec:
    try:
        return PRESETS[name]
    except KeyError:
        raise KeyError(f"unknown scenario {name!r}; presets: {', '.join(PRESETS)}") from None
