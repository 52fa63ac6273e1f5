"""Run metrics from a telemetry table. Pure numpy; the JSON keys are a contract:
`quadftc run`, the API, the reproduction and scripts read them by name.

Keys: rmse_m, rmse_pre_fault_m, rmse_post_fault_m, max_err_post_fault_m, recovery_time_s,
final_err_m, mpc_solves, mpc_fallbacks, mpc_solve_ms_median, mpc_solve_ms_p99,
constraints_violated (a list of names, empty when none), plus a few extras.

The "post fault" keys and `fault_time_s` are about the first fault that took effect; `faults` has
one window per applied fault event: from its time to the next event's (or the run's end).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

# "Recovered" = the error stays within 5 cm: the scale of the paper's fault-free tracking error
# (mm) is far below it and the paper-fault peak (about 0.1 m) far above, so the band separates them.
RECOVERY_BAND_M = 0.05
# Constraint checks allow for round-off of the solvers' own feasibility tolerance.
CONSTRAINT_TOL = 1e-6
# An input is "on its bound" within this fraction of the bound (the solvers land on it to round-off).
ON_BOUND_REL = 1e-9


def on_bound(magnitude: np.ndarray | float, bound: float) -> np.ndarray:
    """Where an input's magnitude (|u_T - m g| [N], ||u_tau|| [N m]) sits on its bound."""
    return np.asarray(magnitude) >= bound * (1.0 - ON_BOUND_REL)


@dataclass(frozen=True)
class ConstraintLimits:
    """Limits the run is checked against: |uT - mg| <= thrust [N], ||u_tau|| <= torque [N m],
    ||q|| <= attitude [rad] (the tightened command sets (6) and the state set (4))."""

    hover_thrust: float
    thrust: float
    torque: float
    attitude: float


def _rms(x: np.ndarray) -> float | None:
    return float(np.sqrt(np.mean(x**2))) if x.size else None


def recovery_time(t: np.ndarray, err: np.ndarray, t_fault: float, band: float = RECOVERY_BAND_M) -> float | None:
    """Time after t_fault until err stays within band for the rest of the run [s].

    0 when it never leaves the band; None when it is outside the band at the end (not recovered).
    """
    after = t >= t_fault
    outside = np.nonzero(after & (err > band))[0]
    if outside.size == 0:
        return 0.0
    last = outside[-1]
    if last == len(t) - 1:
        return None
    return float(t[last + 1] - t_fault)


@dataclass(frozen=True)
class AppliedFault:
    """A fault event that took effect: its time [s] and kind (a FaultSpec kind, e.g. rotor_loe)."""

    at_s: float
    kind: str


def fault_windows(t: np.ndarray, err: np.ndarray, faults: list[AppliedFault]) -> list[dict[str, Any]]:
    """One window per applied fault, in time order: from its time to the next later event's time
    (events at the same time share a window) or to the end of the run. Per window the peak error,
    the recovery time (None: still outside the band when the window closes) and the mean error
    over the window's last 5 s (all of it when shorter)."""
    ordered = sorted(faults, key=lambda f: f.at_s)
    times = sorted({f.at_s for f in ordered})
    windows = []
    for f in ordered:
        later = [x for x in times if x > f.at_s]
        inside = (t >= f.at_s) & (t < later[0]) if later else t >= f.at_s
        tw, ew = t[inside], err[inside]
        windows.append(
            {
                "at_s": f.at_s,
                "kind": f.kind,
                "until_s": later[0] if later else (float(t[-1]) if t.size else f.at_s),
                "peak_err_m": float(ew.max()) if ew.size else None,
                "recovery_time_s": recovery_time(tw, ew, f.at_s) if ew.size else None,
                "mean_err_last_5s_m": float(ew[tw >= tw[-1] - 5.0].mean()) if ew.size else None,
            }
        )
    return windows


def constraint_violations(uT: np.ndarray, u_tau: np.ndarray, q: np.ndarray, limits: ConstraintLimits) -> list[str]:
    violated = []
    if np.any(np.abs(uT - limits.hover_thrust) > limits.thrust + CONSTRAINT_TOL):
        violated.append("thrust_command")
    if np.any(np.linalg.norm(u_tau, axis=1) > limits.torque + CONSTRAINT_TOL):
        violated.append("torque_command")
    if np.any(np.linalg.norm(q, axis=1) > limits.attitude + CONSTRAINT_TOL):
        violated.append("attitude")
    return violated


def compute_metrics(
    t: np.ndarray,
    p: np.ndarray,
    pd: np.ndarray,
    uT: np.ndarray,
    u_tau: np.ndarray,
    q: np.ndarray,
    solve_ms: np.ndarray,
    fallbacks: np.ndarray,
    relaxed: np.ndarray,
    limits: ConstraintLimits,
    t_fault: float | None,
    faults: list[AppliedFault] | None = None,
    solve_t: np.ndarray | None = None,
    outer_uT: np.ndarray | None = None,
) -> dict[str, Any]:
    """t [s] (n,), p/pd [m] (n,3), uT [N] (n,), u_tau [N m] (n,3), q [rad] (n,3); solve_ms,
    fallbacks, relaxed: one entry per MPC solve; t_fault: the first applied fault's time [s];
    faults: every applied fault event (windows in `faults`); solve_t [s]: the time of each MPC
    solve; outer_uT [N]: u_T at every outer sample (the rate it is set at)."""
    err = np.linalg.norm(p - pd, axis=1)
    pre = err if t_fault is None else err[t < t_fault]
    post = np.empty(0) if t_fault is None else err[t >= t_fault]
    solve_ms = np.asarray(solve_ms, float)
    solve_t = np.asarray(solve_t if solve_t is not None else np.full(solve_ms.size, np.inf), float)
    after = solve_t >= (np.inf if t_fault is None else t_fault)
    outer_uT = np.asarray(outer_uT if outer_uT is not None else np.empty(0), float)
    thrust_sat = on_bound(np.abs(outer_uT - limits.hover_thrust), limits.thrust)
    torque_sat = on_bound(np.linalg.norm(u_tau, axis=1), limits.torque) if u_tau.size else np.empty(0, bool)
    return {
        "rmse_m": _rms(err),
        "rmse_pre_fault_m": _rms(pre),
        "rmse_post_fault_m": _rms(post),
        "max_err_post_fault_m": float(post.max()) if post.size else None,
        "recovery_time_s": None if t_fault is None else recovery_time(t, err, t_fault),
        "final_err_m": float(err[-1]) if err.size else None,
        "max_err_m": float(err.max()) if err.size else None,
        "mean_err_last_5s_m": float(err[t >= t[-1] - 5.0].mean()) if err.size else None,
        "mpc_solves": int(solve_ms.size),
        "mpc_fallbacks": int(np.sum(fallbacks)),
        "mpc_relaxed": int(np.sum(relaxed)),
        "mpc_solve_ms_median": float(np.median(solve_ms)) if solve_ms.size else None,
        "mpc_solve_ms_p99": float(np.percentile(solve_ms, 99)) if solve_ms.size else None,
        "mpc_solves_after_fault": None if t_fault is None else int(after.sum()),
        "mpc_fallbacks_after_fault": None if t_fault is None else int(np.sum(np.asarray(fallbacks)[after])),
        "thrust_on_bound_frac": float(thrust_sat.mean()) if thrust_sat.size else None,
        "torque_on_bound_frac": float(torque_sat.mean()) if torque_sat.size else None,
        "constraints_violated": constraint_violations(uT, u_tau, q, limits),
        "fault_time_s": t_fault,
        "faults": fault_windows(t, err, faults or []),
        "sim_time_s": float(t[-1]) if t.size else 0.0,
    }
