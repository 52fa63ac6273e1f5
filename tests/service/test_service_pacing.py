"""A real-time run's pacing report (the whole flight's figures and its last seconds' apart) and when a
run's live metrics are recomputed."""

from __future__ import annotations

import pytest

from quadftc.api.runs import Pacing
from quadftc.api.schemas import PACING_RECENT_S

PERIOD_S = 0.02


def test_a_stall_at_the_start_stays_in_the_flight_and_leaves_the_recent_figures():
    pacing = Pacing(PERIOD_S)
    for k in range(2000):  # 40 s: a stall of 10 steps at the start, then on time
        pacing.add(0.05 if k < 10 else 0.0004)
    report = pacing.report()
    assert report["steps"] == 2000 and report["missed"] == 10 and report["late_ms_max"] == pytest.approx(50.0)
    assert report["first_missed"] == list(range(1, 11))
    recent = report["recent"]
    assert recent["seconds"] == PACING_RECENT_S and recent["steps"] == round(PACING_RECENT_S / PERIOD_S)
    assert recent["missed"] == 0 and recent["late_ms_max"] == pytest.approx(0.4)


def test_a_miss_in_the_last_seconds_counts_in_both():
    pacing = Pacing(PERIOD_S)
    for k in range(1000):
        pacing.add(0.03 if k == 990 else 0.001)
    report = pacing.report()
    assert report["missed"] == report["recent"]["missed"] == 1
    assert report["recent"]["late_ms_max"] == pytest.approx(30.0)


def test_a_short_flight_is_all_recent_and_an_empty_one_has_no_figures():
    pacing = Pacing(PERIOD_S)
    assert pacing.report()["recent"] == {
        "seconds": 0.0,
        "steps": 0,
        "missed": 0,
        "late_ms_median": None,
        "late_ms_p99": None,
        "late_ms_max": None,
    }
    for _ in range(50):
        pacing.add(0.002)
    assert pacing.report()["recent"]["seconds"] == pytest.approx(1.0)
    assert pacing.report()["recent"]["late_ms_median"] == pytest.approx(2.0)


def test_live_metrics_come_less_often_only_once_they_cost_more_than_their_share():
    from quadftc.api.runs import METRICS_SHARE, next_metrics_at

    assert next_metrics_at(100.0, 0.001, 1.0) == 101.0  # a short flight's: every interval
    # a long flight's, 10 ms a recomputation: no more than its share of the worker's time
    assert next_metrics_at(100.0, 0.010, 1.0) == pytest.approx(100.0 + 0.010 / METRICS_SHARE)
    assert next_metrics_at(100.0, 0.010, 1.0) > 101.0
