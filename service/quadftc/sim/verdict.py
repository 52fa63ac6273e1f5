"""A run's verdict, defined once for the service, the command line, the envelope and the
reproduction: `outcome` is one of OUTCOMES, `outcome_reason` says why in the user's terms.

- lost: the run ended early because the vehicle was lost (state not finite, error past its bound,
  below the ground; quadftc.sim.watch decides, the spec's `lost_when` sets the bounds);
- tracked: no fault took effect, and the flight meets the tolerance below (its start aside);
- recovered: a fault took effect and the flight after it meets the tolerance;
- degraded: it flew on, but misses the tolerance (the reasons list what it misses).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from quadftc.sim.status import RunStatus

OUTCOMES: tuple[str, ...] = ("tracked", "recovered", "degraded", "lost")


def _m(x: float | None) -> str:
    return "n/a" if x is None else f"{x:.3g} m"


def _over(x: float | None, bound: float) -> bool:
    return x is None or not math.isfinite(x) or x > bound


@dataclass(frozen=True)
class Tolerance:
    """A run tolerates its fault when all of these hold (CHOICE: the paper states no criterion):

    - it flew to the end (not lost: a finite state, inside the loss bounds);
    - peak position error after the fault <= peak_m (the paper's fault: about 0.1 m);
    - mean position error over the last 5 s <= last5_m (the paper's fault without adaptation
      settles at about 0.19 m, which the paper calls a deterioration, so it must fail);
    - MPC fallbacks to the Lemma-1 solution after the fault <= fallback_frac of the solves
      after it (no fallback storm);
    - no constraint violated: the command sets Omega_T, Omega_tau of (6) and the attitude set (4)
      ||q|| <= q_bar (quadftc.sim.metrics.constraint_violations).

    A run without a fault is held to the same, over the whole run and without the peak (the
    error of a far start is the start's, not a fault's)."""

    peak_m: float = 0.5
    last5_m: float = 0.10
    fallback_frac: float = 0.05

    def shortfalls(self, metrics: dict[str, Any]) -> list[str]:
        """What the flight misses of the tolerance (empty: none), from its metrics."""
        why = []
        faulted = metrics.get("fault_time_s") is not None
        peak, last5 = metrics.get("max_err_post_fault_m"), metrics.get("mean_err_last_5s_m")
        if faulted and _over(peak, self.peak_m):
            why.append(f"peak error after the fault {_m(peak)} > {self.peak_m:g} m")
        if _over(last5, self.last5_m):
            why.append(f"mean error over the last 5 s {_m(last5)} > {self.last5_m:g} m")
        if faulted:
            solves, fallbacks = (
                metrics.get("mpc_solves_after_fault") or 0,
                metrics.get("mpc_fallbacks_after_fault") or 0,
            )
        else:
            solves, fallbacks = metrics.get("mpc_solves") or 0, metrics.get("mpc_fallbacks") or 0
        if fallbacks > self.fallback_frac * max(solves, 1):
            why.append(f"{fallbacks} of {solves} MPC solves{' after the fault' if faulted else ''} fell back")
        if metrics.get("constraints_violated"):
            why.append("violated: " + ", ".join(metrics["constraints_violated"]))
        return why

    def judge(self, status: str, metrics: dict[str, Any]) -> tuple[bool, list[str]]:
        """(tolerated, the reasons it is not) of a run that ended with `status`."""
        if status != RunStatus.finished:
            return False, [
                f"run {status}" + (f": {metrics['outcome_reason']}" if metrics.get("outcome_reason") else "")
            ]
        why = self.shortfalls(metrics)
        return not why, why

    def describe(self) -> str:
        return (
            f"finished with a finite state; peak error after the fault ≤ {self.peak_m:g} m; mean error over "
            f"the last 5 s ≤ {self.last5_m:g} m; MPC fallbacks after the fault ≤ {100 * self.fallback_frac:g} % "
            "of the solves after it; no constraint violated (command sets Ω_T, Ω_τ of (6) and the "
            "attitude set ‖q‖ ≤ q̄ of (4))"
        )


TOLERANCE = Tolerance()


def verdict(
    status: str, metrics: dict[str, Any], lost_reason: str | None = None, tolerance: Tolerance = TOLERANCE
) -> tuple[str | None, str]:
    """(outcome, outcome_reason) of a run with these metrics that stands at `status`. A failed run
    (the plant or the service broke, not the flight) has no outcome; a live or stopped run's
    verdict is of the part flown so far."""
    if status == RunStatus.lost:
        return "lost", lost_reason or "the vehicle was lost"
    if status == RunStatus.failed:
        return None, "no verdict: the run failed before its end"
    why = tolerance.shortfalls(metrics)
    t_fault = metrics.get("fault_time_s")
    if t_fault is None:
        outcome, text = ("tracked", "no fault; tracked the reference") if not why else ("degraded", "no fault; ")
    else:
        outcome, text = ("recovered", f"recovered from the fault at {t_fault:.2f} s") if not why else ("degraded", "")
    if why:
        text += "; ".join(why)
    if status == RunStatus.stopped:
        text = f"stopped at {metrics.get('sim_time_s', 0.0):.2f} s; so far: {text}"
    elif status in (RunStatus.created, RunStatus.running):
        text = f"so far: {text}"
    return outcome, text
