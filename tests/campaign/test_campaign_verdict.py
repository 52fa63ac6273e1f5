"""A campaign row's verdict: the run metrics' own, judged again only under another tolerance;
a flight without a verdict (its plant failed) is counted as lost."""

from __future__ import annotations

from quadftc.campaign.verdict import outcome
from quadftc.sim.verdict import Tolerance

FAULTED = {
    "fault_time_s": 15.0,
    "max_err_post_fault_m": 0.1,
    "mean_err_last_5s_m": 0.04,
    "mpc_solves_after_fault": 100,
    "mpc_fallbacks_after_fault": 0,
    "constraints_violated": [],
}
EXTRA = {"finite": True}


def test_the_metrics_own_verdict_is_the_rows():
    own = {**FAULTED, "outcome": "degraded", "outcome_reason": "saturated"}
    assert outcome("finished", own, EXTRA) == ("degraded", "saturated")


def test_a_flight_without_a_verdict_is_lost():
    got, reason = outcome("failed", {**FAULTED, "outcome": None}, EXTRA)
    assert got == "lost" and reason == "run failed"


def test_another_tolerance_judges_again():
    own = {**FAULTED, "outcome": "recovered", "outcome_reason": "recovered from the fault at 15.00 s"}
    got, reason = outcome("finished", own, EXTRA, Tolerance(peak_m=0.05))
    assert got == "degraded" and "peak error after the fault 0.1 m > 0.05 m" in reason
