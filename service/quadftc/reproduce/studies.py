"""The studies of Section 6 as data: the scenarios behind Fig. 5-11 and the fault-tolerance sweep's
axes and grids. Pure: specs in, specs out; nothing here flies or touches a file.

Every spec derives from the named presets of quadftc/sim/presets.py (one source for the paper's
set-up and its fault), with the variations each study needs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from quadftc.sim.presets import PAPER_FAULT_S, paper_fault_events, preset
from quadftc.sim.scenario import InitialSpec, LostWhen, ScenarioSpec, WrenchFault


@dataclass(frozen=True)
class Run:
    """One flight of a study. `keep`: return its whole telemetry (figure runs); otherwise only
    metrics travel back from the worker (the sweep has hundreds of runs)."""

    name: str
    spec: ScenarioSpec
    keep: bool = False


# --------------------------------------------------------------------------------------------
# Fig. 5-11
# --------------------------------------------------------------------------------------------

# Section 6.2.2 (Fig. 9 left): initial positions away from the path's start p(0) = [11, 0, 20] m,
# from rest. CHOICE: the paper gives neither the positions nor the velocities; these are 4-6 m
# off along each axis and two diagonals (one is the far-start preset).
FAR_STARTS_FULL: tuple[tuple[float, float, float], ...] = (
    (16.0, 0.0, 20.0),
    (6.0, 0.0, 20.0),
    (11.0, 5.0, 20.0),
    (11.0, -5.0, 20.0),
    (11.0, 0.0, 25.0),
    (11.0, 0.0, 15.0),
    (14.0, -3.0, 17.0),
    (8.0, 4.0, 23.0),
)
FAR_STARTS_QUICK: tuple[tuple[float, float, float], ...] = ((14.0, -3.0, 17.0), (11.0, 0.0, 25.0))
# A far start begins 5-6 m off the path, at or beyond the default 5 m loss bound: a start exactly
# 5 m off would count as lost at its first step. The convergence study watches the whole 30 s.
FAR_START_LOST = LostWhen(err_above_m=20.0)

# The three cases of Fig. 5-8, in plotting order.
PAPER_CASES: tuple[str, ...] = ("paper-nominal", "paper-fault", "paper-fault-noadapt")


def far_start_name(p0: tuple[float, float, float], anti_windup: bool = False) -> str:
    return ("roc-aw" if anti_windup else "roc") + "/p0=" + ",".join(f"{x:g}" for x in p0)


def figure_runs(quick: bool = False) -> list[Run]:
    """The flights behind Fig. 5-11 (telemetry kept). The far starts and the waypoints fly the
    paper's laws and, beside them, the anti-windup CHOICE (not in the paper: the estimates are
    held while the inputs saturate), so the report shows what the saturation does to (17)."""
    runs = [Run(name, preset(name), keep=True) for name in PAPER_CASES]
    nominal = preset("paper-nominal")
    for aw in (False, True):
        for p0 in FAR_STARTS_QUICK if quick else FAR_STARTS_FULL:
            init = InitialSpec(p=list(p0), v=[0.0, 0.0, 0.0])
            name = far_start_name(p0, aw)
            what = f"Section 6.2.2: start at {list(p0)} m from rest" + ("; anti-windup" if aw else "")
            spec = nominal.with_overrides(
                name=name, initial=init, controller={"anti_windup": aw}, description=what, lost_when=FAR_START_LOST
            )
            runs.append(Run(name, spec, keep=True))
    for name in ("waypoints", "gust", "mass-drop"):
        spec = preset(name)
        runs.append(Run(name, spec, keep=True))
        runs.append(
            Run(
                f"{name}-noadapt",
                spec.with_overrides(
                    name=f"{name}-noadapt",
                    controller={"adapt": False},
                    description=spec.description + "; adaptation off",
                ),
                keep=True,
            )
        )
    wp = preset("waypoints")
    runs.append(
        Run(
            "waypoints-aw",
            wp.with_overrides(
                name="waypoints-aw", controller={"anti_windup": True}, description=wp.description + "; anti-windup"
            ),
            keep=True,
        )
    )
    return runs


# --------------------------------------------------------------------------------------------
# The fault-tolerance envelope of Section 6.2.1
# --------------------------------------------------------------------------------------------

# CHOICE: an additive torque acts along (1, 1, 0)/sqrt(2), the direction of the paper's own
# additive torque (+1 N on rotors 1 and 4 gives sigma_tau0 = [l, l, 0]); the paper gives none.
TORQUE_DIRECTION: tuple[float, float, float] = (1.0 / math.sqrt(2.0), 1.0 / math.sqrt(2.0), 0.0)


@dataclass(frozen=True)
class Axis:
    """One swept fault quantity. Magnitudes are SI (loss of effectiveness as a fraction);
    `scale` converts to the displayed unit. `claim`: the paper's tolerated maximum (Section 6.2.1)."""

    key: str
    label: str
    unit: str
    scale: float
    full_grid: tuple[float, ...]
    quick_grid: tuple[float, ...]
    claim: float


def _grid(lo: float, hi: float, step: float) -> tuple[float, ...]:
    n = round((hi - lo) / step)
    return tuple(round(lo + i * step, 10) for i in range(n + 1))


AXES: tuple[Axis, ...] = (
    Axis(
        "loe",
        "loss of effectiveness L (all forces and torques)",
        "%",
        100.0,
        _grid(0.0, 0.30, 0.01),
        (0.0, 0.04, 0.08, 0.10, 0.20),
        0.17,
    ),
    Axis("thrust", "additive thrust ΔT (sigma_T0)", "N", 1.0, _grid(-7.5, 7.5, 0.5), (-4.0, -1.0, 0.0, 1.0, 4.0), 3.2),
    Axis(
        "torque",
        "additive torque Δτ along (1,1,0)/√2 (sigma_tau0)",
        "N·m",
        1.0,
        _grid(-3.0, 3.0, 0.2),
        (-2.0, -1.0, 0.0, 1.0, 2.5),
        1.6,
    ),
)
AXIS = {a.key: a for a in AXES}

ENVELOPE_T_BARS: tuple[float, ...] = (2.0, 6.0)  # the paper's T-bar and one at which 17 % can hover
# The full version also sweeps the faults alone at a T-bar with room to spare over the 17 % hover
# bound (5.3 N), to show where the paper's loss of effectiveness is tolerated in flight.
ENVELOPE_T_BAR_MARGIN: float = 8.0


def paper_wrench() -> WrenchFault:
    """The wrench part of the paper's fault (its 10 % loss of effectiveness)."""
    (wrench,) = [f for f in paper_fault_events() if isinstance(f, WrenchFault)]
    return wrench


def anchor(axis: str, combined: bool) -> float:
    """The magnitude the tolerated interval is grown from: no extra fault, or the paper's own
    10 % when the loss of effectiveness is swept inside the paper's fault."""
    return round(1.0 - paper_wrench().sigma_T, 10) if (axis == "loe" and combined) else 0.0


def envelope_faults(axis: str, magnitude: float, combined: bool, at_s: float = PAPER_FAULT_S) -> list:
    """The faults of one sweep point, all at `at_s`.

    alone:    loe -> sigma_T = sigma_tau = 1 - L; thrust -> sigma_T0 = ΔT; torque -> sigma_tau0 = Δτ d.
    combined: the paper's fault (+1 N on rotors 1 and 4, 10 % loss) with, for loe, its 10 %
              replaced by L, and for thrust/torque the additive term added on top.
    """
    if axis not in AXIS:
        raise ValueError(f"unknown envelope axis {axis!r}; axes: {', '.join(AXIS)}")
    m = float(magnitude)
    if axis == "loe":
        if not 0.0 <= m <= 1.0:
            raise ValueError(f"loss of effectiveness must lie in [0, 1], got {m}")
        update: dict[str, float | list[float]] = {"sigma_T": 1.0 - m, "sigma_tau": [1.0 - m] * 3}
    elif axis == "thrust":
        update = {"sigma_T0": m}
    else:
        update = {"sigma_tau0": [m * c for c in TORQUE_DIRECTION]}
    if not combined:
        return [WrenchFault.model_validate({"at_s": at_s, **update})]
    events = paper_fault_events(at_s)
    return [f.model_copy(update=update) if isinstance(f, WrenchFault) else f for f in events]


def envelope_name(axis: str, magnitude: float, combined: bool, T_bar: float) -> str:
    return f"env/T={T_bar:g}/{'combined' if combined else 'alone'}/{axis}={magnitude:+.6g}"


def envelope_spec(axis: str, magnitude: float, combined: bool, T_bar: float) -> ScenarioSpec:
    """The paper's spiral with the sweep point's fault at 15 s and thrust bound T-bar [N]."""
    what = "with the paper's fault" if combined else "alone"
    return preset("paper-nominal").with_overrides(
        name=envelope_name(axis, magnitude, combined, T_bar),
        controller={"T_bar": T_bar},
        faults=envelope_faults(axis, magnitude, combined),
        description=f"Section 6.2.1 envelope: {AXIS[axis].label} = {magnitude:g} {what}, T_bar = {T_bar:g} N",
    )


def envelope_run(axis: str, magnitude: float, combined: bool, T_bar: float) -> Run:
    return Run(envelope_name(axis, magnitude, combined, T_bar), envelope_spec(axis, magnitude, combined, T_bar))
