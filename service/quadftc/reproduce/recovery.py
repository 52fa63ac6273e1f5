"""The recovery studies as data: the controllers side by side on every Section 6 study and on the
envelope's claimed maxima, the sensitivity of the recovery to each gain, horizon and reading of
the adaptive laws, and the anti-windup CHOICE on the flights that saturate. Pure: specs in, specs
out; nothing here flies.

Run names: `cmp/<controller>/<study>`, `cmp-env/<controller>/<axis>=<m>`, `sens/<param>=<x>`,
`aw/<variant>/<study>`. Flights another study already makes (the paper's cases, the far starts,
the no-adaptation runs of Section 6) are not flown twice: `comparison_name` maps to them.
"""

from __future__ import annotations

from dataclasses import dataclass

from quadftc.control.config import ControllerConfig
from quadftc.reproduce.studies import (
    AXES,
    FAR_START_LOST,
    FAR_STARTS_FULL,
    FAR_STARTS_QUICK,
    Run,
    envelope_faults,
    far_start_name,
)
from quadftc.sim.presets import preset
from quadftc.sim.scenario import InitialSpec, ScenarioSpec, WrenchFault

# The controllers compared, with the spec's controller settings that select each.
CONTROLLERS: dict[str, dict[str, object]] = {
    "paper": {},
    "tuned": {"profile": "tuned"},
    "no-adaptation": {"adapt": False},
    "pid": {"kind": "pid"},
}
CONTROLLER_LABELS = {
    "paper": "paper (Section 6 gains)",
    "tuned": "tuned profile",
    "no-adaptation": "paper, adaptation off",
    "pid": "cascaded PID",
}

# The Section 6 studies each controller flies (the far starts separately, one run per start);
# the quick version flies fewer, to stay quick.
STUDIES: tuple[str, ...] = ("paper-nominal", "paper-fault", "waypoints", "gust", "mass-drop")
STUDIES_QUICK: tuple[str, ...] = ("paper-nominal", "paper-fault", "gust")

# The flights of Section 6's own studies that are these (controller, study) pairs already.
_EXISTING = {
    ("paper", "paper-nominal"): "paper-nominal",
    ("paper", "paper-fault"): "paper-fault",
    ("no-adaptation", "paper-fault"): "paper-fault-noadapt",
    ("paper", "waypoints"): "waypoints",
    ("no-adaptation", "waypoints"): "waypoints-noadapt",
    ("paper", "gust"): "gust",
    ("no-adaptation", "gust"): "gust-noadapt",
    ("paper", "mass-drop"): "mass-drop",
    ("no-adaptation", "mass-drop"): "mass-drop-noadapt",
}


def far_start_study(p0: tuple[float, float, float]) -> str:
    return "far-start/p0=" + ",".join(f"{x:g}" for x in p0)


def comparison_name(controller: str, study: str) -> str:
    """The run that flies `study` with `controller` (an existing Section 6 run where there is one)."""
    if (controller, study) in _EXISTING:
        return _EXISTING[(controller, study)]
    if controller == "paper" and study.startswith("far-start/"):
        return "roc/" + study.split("/", 1)[1]
    return f"cmp/{controller}/{study}"


def _far_spec(p0: tuple[float, float, float]) -> ScenarioSpec:
    init = InitialSpec(p=list(p0), v=[0.0, 0.0, 0.0])
    return preset("paper-nominal").with_overrides(
        initial=init, description=f"Section 6.2.2: start at {list(p0)} m from rest", lost_when=FAR_START_LOST
    )


def far_starts(quick: bool) -> tuple[tuple[float, float, float], ...]:
    return FAR_STARTS_QUICK[:1] if quick else FAR_STARTS_FULL


def study_spec(study: str) -> ScenarioSpec:
    if study.startswith("far-start/"):
        p0 = tuple(float(x) for x in study.split("=", 1)[1].split(","))
        return _far_spec((p0[0], p0[1], p0[2]))
    if study == "heavy":
        return heavy_spec()
    return preset(study)


def comparison_studies(quick: bool) -> list[str]:
    return list(STUDIES_QUICK if quick else STUDIES) + [far_start_study(p) for p in far_starts(quick)]


# Telemetry is kept for the runs the comparison figure draws.
_KEEP = {"paper-fault"}


def comparison_runs(quick: bool) -> list[Run]:
    """Every (controller, study) pair that no Section 6 study flies already."""
    runs = []
    for controller, settings in CONTROLLERS.items():
        for study in comparison_studies(quick):
            name = comparison_name(controller, study)
            if not name.startswith("cmp/"):
                continue
            base = study_spec(study)
            spec = base.with_overrides(
                name=name,
                controller=settings,
                description=f"{base.description}; {CONTROLLER_LABELS[controller]}",
            )
            runs.append(Run(name, spec, keep=study in _KEEP))
    return runs


# --------------------------------------------------------------------------------------------
# The envelope's claimed maxima (Section 6.2.1), per controller
# --------------------------------------------------------------------------------------------

ENVELOPE_T_BAR = 2.0  # the paper's


def envelope_points(quick: bool) -> list[tuple[str, float]]:
    """(axis, magnitude): the paper's claimed maxima, and in the full version also half of each
    and, for the additive faults, their negatives."""
    claims = [(a.key, a.claim) for a in AXES]
    if quick:
        return claims
    halves = [(a.key, 0.5 * a.claim) for a in AXES]
    negatives = [(k, -m) for k, m in claims + halves if k != "loe"]
    return sorted(set(claims + halves + negatives))


def envelope_cmp_name(controller: str, axis: str, magnitude: float) -> str:
    return f"cmp-env/{controller}/{axis}={magnitude:+.6g}"


def envelope_comparison_runs(quick: bool) -> list[Run]:
    runs = []
    for controller, settings in CONTROLLERS.items():
        for axis, m in envelope_points(quick):
            name = envelope_cmp_name(controller, axis, m)
            spec = preset("paper-nominal").with_overrides(
                name=name,
                controller={**settings, "T_bar": ENVELOPE_T_BAR},
                faults=envelope_faults(axis, m, combined=False),
                description=f"envelope point {axis} = {m:g} alone, T_bar = {ENVELOPE_T_BAR:g} N; "
                + CONTROLLER_LABELS[controller],
            )
            runs.append(Run(name, spec))
    return runs


# --------------------------------------------------------------------------------------------
# Sensitivity of the recovery to each gain, horizon and reading of the laws
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Variation:
    """One parameter changed from the paper's value; `gains` are the spec's `controller.gains`.
    `structural`: it changes the MPC's NLP, so the flight uses the interpreted SQP (the same
    algorithm; compiling a new solver takes minutes)."""

    param: str
    label: str
    value: object
    gains: dict[str, object]
    structural: bool


_PAPER = ControllerConfig.paper()
# (spec key, label, paper value, structural)
_SCALED: tuple[tuple[str, str, float, bool], ...] = (
    ("kappa_p", "κp", _PAPER.gains.kappa_p, False),
    ("kappa_p0", "κp0", _PAPER.gains.kappa_p0, False),
    ("kappa_q", "κq", _PAPER.gains.kappa_q, False),
    ("kappa_q0", "κq0", _PAPER.gains.kappa_q0, False),
    ("lambda_p", "λp", _PAPER.gains.lambda_p, True),
    ("lambda_q", "λq", _PAPER.gains.lambda_q, False),
    ("c_p", "cp", _PAPER.gains.c_p, False),
    ("c_q", "cq", _PAPER.gains.c_q, False),
    ("eps", "ε (27), (28)", _PAPER.gains.eps, False),
    ("RT", "R_T", _PAPER.mpc.RT, True),
)
SENSITIVITY_FACTORS = (0.5, 2.0)


# The quick version's few (compiled, so fast): the gains the recovery is most sensitive to.
QUICK_SENSITIVITY = ("kappa_p0", "kappa_q0", "lambda_q", "inner_adapt_literal")


def sensitivity_variations(quick: bool = False) -> list[Variation]:
    """Each parameter at half and twice the paper's value (ε at most 1), the vector weights Q, R_q
    scaled whole, the horizons Np and N at half and twice, and (27) read with ε¹ instead of ε²
    (quick: only the parameters of QUICK_SENSITIVITY)."""
    every = _all_variations()
    return [v for v in every if v.param in QUICK_SENSITIVITY] if quick else every


def _all_variations() -> list[Variation]:
    out = []
    for key, label, base, structural in _SCALED:
        for f in SENSITIVITY_FACTORS:
            x = min(base * f, 1.0) if key == "eps" else base * f
            out.append(Variation(key, label, x, {key: x}, structural))
    for key, label, vec in (("Q", "Q", _PAPER.mpc.Q), ("Rq", "R_q", _PAPER.mpc.Rq)):
        for f in SENSITIVITY_FACTORS:
            scaled = [v * f for v in vec]
            out.append(Variation(key, label, f, {key: scaled}, True))
    for key, label, n in (("Np", "Np", _PAPER.mpc.Np), ("N", "N (the sampling of (17))", _PAPER.N)):
        for value in (max(1, n // 2), 2 * n):
            out.append(Variation(key, label, value, {key: value}, True))
    out.append(Variation("inner_adapt_literal", "(27) with ε¹ on s_q", False, {"inner_adapt_literal": False}, False))
    return out


def sensitivity_name(v: Variation) -> str:
    value = f"x{v.value:g}" if v.param in ("Q", "Rq") else f"{v.value}"
    return f"sens/{v.param}={value}"


def sensitivity_runs(quick: bool = False) -> list[Run]:
    """The paper fault with each variation: its pre-fault part is the nominal flight, so one run
    gives the nominal RMSE, the recovery and the final estimates (telemetry kept for the last)."""
    base = preset("paper-fault")
    runs = []
    for v in sensitivity_variations(quick):
        settings: dict[str, object] = {"gains": v.gains}
        if v.structural:
            settings["codegen"] = False
        name = sensitivity_name(v)
        spec = base.with_overrides(name=name, controller=settings, description=f"paper fault, {v.label} = {v.value}")
        runs.append(Run(name, spec, keep=True))
    return runs


# --------------------------------------------------------------------------------------------
# Anti-windup on the flights that saturate
# --------------------------------------------------------------------------------------------

# 3 % heavier than Table 1: hovering takes 0.77 N of the 1.5 N above m g (at 5 % the vehicle cannot
# brake the spiral's descent at its end inside the thrust bound and sinks under the path)
HEAVY_FACTOR = 1.03


def heavy_spec() -> ScenarioSpec:
    """The spiral flown by a vehicle 3 % heavier than the controller's model. For the translation
    this is σ_T = 1/1.03 from the start (σ_p = m/σ_T is the mass the thrust accelerates);
    CHOICE: the inertia stays Table 1's (the plant's mass is not a spec setting)."""
    fault = WrenchFault(sigma_T=1.0 / HEAVY_FACTOR, at_s=0.0)
    return preset("paper-nominal").with_overrides(
        faults=[fault], description="the spiral with a vehicle 3 % heavier than the model (σ_T = 1/1.03 from 0 s)"
    )


# The anti-windup variants: the paper's laws with the CHOICE off / on, the tuned gains with it
# on (the tuned profile) / off (the frontier: what the tuned gains do under the paper's laws).
AW_VARIANTS: dict[str, dict[str, object]] = {
    "paper": {"anti_windup": False},
    "paper+aw": {"anti_windup": True},
    "tuned": {"profile": "tuned"},
    "tuned-aw-off": {"profile": "tuned", "anti_windup": False},
}


def aw_studies(quick: bool) -> list[str]:
    first = ["paper-fault", "heavy"] if quick else ["paper-fault", "waypoints", "heavy"]
    return first + [far_start_study(p) for p in far_starts(quick)]


def aw_name(variant: str, study: str) -> str:
    """The run (an existing one where the same flight is flown already)."""
    if variant == "paper":
        return {"paper-fault": "paper-fault", "waypoints": "waypoints"}.get(study) or (
            far_start_name(_p0(study)) if study.startswith("far-start/") else f"aw/paper/{study}"
        )
    if variant == "paper+aw" and study == "waypoints":
        return "waypoints-aw"
    if variant == "paper+aw" and study.startswith("far-start/"):
        return far_start_name(_p0(study), anti_windup=True)
    if variant == "tuned":
        return comparison_name("tuned", study) if study != "heavy" else "aw/tuned/heavy"
    return f"aw/{variant}/{study}"


def _p0(study: str) -> tuple[float, float, float]:
    x = [float(v) for v in study.split("=", 1)[1].split(",")]
    return (x[0], x[1], x[2])


def aw_runs(quick: bool) -> list[Run]:
    runs = []
    for variant, settings in AW_VARIANTS.items():
        for study in aw_studies(quick):
            name = aw_name(variant, study)
            if not name.startswith("aw/"):
                continue
            base = study_spec(study)
            spec = base.with_overrides(name=name, controller=settings, description=f"{base.description}; {variant}")
            runs.append(Run(name, spec))
    return runs


def recovery_runs(quick: bool) -> list[Run]:
    """Every flight of these studies (the quick version's sensitivity: a few compiled variations)."""
    return comparison_runs(quick) + envelope_comparison_runs(quick) + aw_runs(quick) + sensitivity_runs(quick)
