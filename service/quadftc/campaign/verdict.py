"""Judging a flight: the counts the run metrics do not split at the fault (from its telemetry),
and the verdict `outcome` of a row: the run metrics' own (quadftc.sim.verdict, the one definition
the service, the envelope and the campaigns share).
"""

from __future__ import annotations

import numpy as np

from quadftc.sim.metrics import on_bound
from quadftc.sim.telemetry import INDEX, span
from quadftc.sim.verdict import OUTCOMES as OUTCOMES  # the campaign's figures count them
from quadftc.sim.verdict import TOLERANCE, Tolerance, verdict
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
    thrust_on_bound = on_bound(np.abs(uT - hover_thrust), uT_halfwidth)
    extra.update(
        {
            "solves_after": int(outer.sum()),
            "fallbacks_after": int(data[outer, INDEX["mpc_fallback"]].sum()),
            "relaxed_after": int(data[outer, INDEX["mpc_relaxed"]].sum()),
            "thrust_on_bound_frac_after": float(thrust_on_bound[after].mean()) if after.any() else None,
        }
    )
    return extra


def outcome(status: str, metrics: dict, extra: dict, tolerance: Tolerance | None = None) -> tuple[str, str]:
    """(outcome, outcome_reason) of a flight: the run metrics' own verdict (quadftc.sim.verdict),
    judged again only with another `tolerance` than the runs'. A flight that ended without a
    verdict (its plant failed) counts as `lost`: it did not fly its course."""
    if tolerance is None or tolerance == TOLERANCE:
        got, reason = metrics.get("outcome"), str(metrics.get("outcome_reason") or "")
    else:
        got, reason = verdict(status, metrics, metrics.get("outcome_reason"), tolerance)
    if got is None:
        return "lost", reason or f"run {status}"
    return str(got), reason
