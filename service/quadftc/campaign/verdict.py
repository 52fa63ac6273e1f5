"""Judging a flight: the counts the run metrics do not split at the fault (from its telemetry),
the tolerance criteria the envelope and the campaigns share, and the verdict `outcome` of a row.

The verdict's words are the run metrics' own (`tracked`, `recovered`, `degraded`, `lost`): a
metrics dict that carries an `outcome` already is taken as it is.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from quadftc.sim.core import RunStatus
from quadftc.sim.telemetry import INDEX, span
from quadftc.types import FloatArray


def post_fault_extras(data: FloatArray, t_fault: float | None, hover_thrust: float, uT_halfwidth: float) -> dict:
    """Counts the driver's metrics do not split at the fault: MPC solves, fallbacks and (18e)
    relaxations after it, the fraction of inner steps with u_T on the bound of Omega_T, and the
    largest tilt. `data` is a telemetry table (quadftc/sim/telemetry.py COLUMNS)."""
    t = data[:, INDEX["t"]]
    q = data[:, span("q")]
    finite = bool(np.all(np.isfinite(data[:, span("p")])) and np.all(np.isfinite(q)))
    tilt = np.linalg.norm(q, axis=1)
    extra = {"finite": finite, "max_tilt_deg": float(np.degrees(np.nanmax(tilt))) if tilt.size else None}
    after = np.ones(t.shape, bool) if t_fault is None else t >= t_fault
    outer = (data[:, INDEX["outer"]] == 1.0) & after
    uT = data[:, INDEX["uT"]]
    on_bound = np.abs(uT - hover_thrust) >= uT_halfwidth * (1.0 - 1e-9)
    extra.update(
        {
            "solves_after": int(outer.sum()),
            "fallbacks_after": int(data[outer, INDEX["mpc_fallback"]].sum()),
            "relaxed_after": int(data[outer, INDEX["mpc_relaxed"]].sum()),
            "thrust_on_bound_frac_after": float(on_bound[after].mean()) if after.any() else None,
        }
    )
    return extra


@dataclass(frozen=True)
class Tolerance:
    """A run tolerates its fault when all of these hold (CHOICE: the paper states no criterion):

    - it flew to the end with a finite state (no plant failure, no divergence);
    - peak position error after the fault <= peak_m (the paper's fault: about 0.1 m);
    - mean position error over the last 5 s <= last5_m (the paper's fault without adaptation
      settles at about 0.19 m, which the paper calls a deterioration, so it must fail);
    - MPC fallbacks to the Lemma-1 solution after the fault <= fallback_frac of the solves
      after it (no fallback storm);
    - no constraint violated: the command sets Omega_T, Omega_tau of (6) and the attitude set (4)
      ||q|| <= q_bar (quadftc.sim.metrics.constraint_violations).
    """

    peak_m: float = 0.5
    last5_m: float = 0.10
    fallback_frac: float = 0.05

    def judge(self, status: str, metrics: dict, extra: dict) -> tuple[bool, list[str]]:
        """(tolerated, the reasons it is not)."""
        if status != RunStatus.finished:
            return False, [f"run {status}"]
        why = []
        if not extra.get("finite", False):
            why.append("state not finite")
        peak, last5 = metrics.get("max_err_post_fault_m"), metrics.get("mean_err_last_5s_m")
        if peak is None or not math.isfinite(peak) or peak > self.peak_m:
            why.append(f"peak error after the fault {_m(peak)} > {self.peak_m:g} m")
        if last5 is None or not math.isfinite(last5) or last5 > self.last5_m:
            why.append(f"mean error over the last 5 s {_m(last5)} > {self.last5_m:g} m")
        solves, fallbacks = extra.get("solves_after", 0), extra.get("fallbacks_after", 0)
        if fallbacks > self.fallback_frac * max(solves, 1):
            why.append(f"{fallbacks} of {solves} MPC solves fell back")
        if metrics.get("constraints_violated"):
            why.append("violated: " + ", ".join(metrics["constraints_violated"]))
        return not why, why

    def describe(self) -> str:
        return (
            f"finished with a finite state; peak error after the fault ≤ {self.peak_m:g} m; mean error over "
            f"the last 5 s ≤ {self.last5_m:g} m; MPC fallbacks after the fault ≤ {100 * self.fallback_frac:g} % "
            "of the solves after it; no constraint violated (command sets Ω_T, Ω_τ of (6) and the "
            "attitude set ‖q‖ ≤ q̄ of (4))"
        )


def _m(x) -> str:
    return "n/a" if x is None else f"{x:.3g} m"


OUTCOMES = ("tracked", "recovered", "degraded", "lost")


def outcome(status: str, metrics: dict, extra: dict, tolerance: Tolerance | None = None) -> tuple[str, str]:
    """(outcome, outcome_reason) of a flight: `lost` when it did not finish with a finite state,
    `tracked`/`recovered` when it meets the tolerance criteria without/with a fault, `degraded`
    otherwise. The run metrics' own verdict wins where they carry one."""
    if "outcome" in metrics:
        return str(metrics["outcome"]), str(metrics.get("outcome_reason") or "")
    faulted = metrics.get("fault_time_s") is not None
    if not faulted:  # no fault: the whole flight is what comes "after" it
        metrics = {**metrics, "max_err_post_fault_m": metrics.get("max_err_m")}
    ok, why = (tolerance or Tolerance()).judge(status, metrics, extra)
    if status != RunStatus.finished or not extra.get("finite", False):
        return "lost", "; ".join(why)
    if ok:
        return ("recovered" if faulted else "tracked"), "meets every tolerance criterion"
    return "degraded", "; ".join(why)
