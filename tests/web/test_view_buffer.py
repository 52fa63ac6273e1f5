"""The view's per-run buffer is bounded: a long run is kept evenly decimated, the newest row apart,
and the charts' running sums (MPC fallbacks) stay exact over the dropped rows."""

from __future__ import annotations

import numpy as np

from quadftc.sim.telemetry import COLUMNS, INDEX
from quadftc.viz.buffer import RunBuffer
from quadftc.viz.plots import CHARTS, chart_data


def rows(n: int) -> np.ndarray:
    r = np.zeros((n, len(COLUMNS)))
    r[:, INDEX["k"]] = np.arange(n)
    r[:, INDEX["t"]] = np.arange(n) * 0.02
    r[:, INDEX["outer"]] = np.arange(n) % 5 == 0
    r[:, INDEX["mpc_fallback"]] = (np.arange(n) % 35 == 0).astype(float)  # on every 7th outer step
    return r


def test_a_long_run_is_kept_decimated_within_the_capacity_with_exact_sums():
    flight = rows(10_000)
    buf = RunBuffer("long", capacity=256)
    for row in flight:
        buf.append(row)
    kept, sums, *_ = buf.snapshot_with_sums()
    assert len(kept) <= 256 and buf.seen == 10_000
    assert np.all(np.diff(kept[:, INDEX["k"]]) == buf.stride)  # evenly spaced from step 0
    assert buf.latest()[INDEX["k"]] == 9_999
    mpc = next(c for c in CHARTS if c.key == "mpc")
    # at each kept outer row the chart counts every fallback up to it, also those of dropped rows
    expected = np.cumsum(flight[:, INDEX["mpc_fallback"]] * flight[:, INDEX["outer"]])
    outer_kept = kept[kept[:, INDEX["outer"]] > 0.5]
    np.testing.assert_array_equal(
        chart_data(mpc, kept, sums=sums, max_points=10**6)[2], expected[outer_kept[:, INDEX["k"]].astype(int)]
    )


def test_replay_loading_decimates_the_same_way():
    flight = rows(10_000)
    buf = RunBuffer.from_telemetry("loaded", flight)
    small = RunBuffer.from_telemetry("small", flight[:100])
    assert buf.n <= buf.capacity and small.n == 100 and small.stride == 1
    kept, sums, *_ = buf.snapshot_with_sums()
    assert sums["mpc_fallback"][-1] == np.sum(flight[: int(kept[-1, 0]) + 1, INDEX["mpc_fallback"]])
