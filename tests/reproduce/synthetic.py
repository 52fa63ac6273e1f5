"""Everything the figures draw, without flying: a smooth made-up telemetry table under every
figure run's name and made-up envelope points. The figures' layout (titles, labels, fonts)
depends on their text, not on the numbers, so the layout checks need no flights."""

from __future__ import annotations

from functools import cache

import numpy as np

from quadftc.reproduce import envelope as env
from quadftc.reproduce.recovery import comparison_runs
from quadftc.reproduce.runner import Outcome
from quadftc.reproduce.studies import FAR_STARTS_QUICK, figure_runs
from quadftc.sim.telemetry import COLUMNS, INDEX


def telemetry(seed: int, n: int = 1500, dt: float = 0.02) -> np.ndarray:
    rng = np.random.default_rng(seed)
    t = np.arange(n) * dt
    phase = rng.uniform(0, 2 * np.pi, len(COLUMNS))
    rows = 1.0 + 0.3 * np.sin(0.4 * t[:, None] + phase[None, :])
    rows[:, INDEX["k"]], rows[:, INDEX["t"]] = np.arange(n), t
    rows[:, INDEX["err"]] = 0.01 + 0.005 * np.sin(t)  # positive: a log axis
    rows[:, INDEX["mass"]] = 2.618 - 0.002 * t
    return rows


def outcomes() -> dict[str, Outcome]:
    runs = figure_runs(quick=True) + comparison_runs(quick=True)  # the Section 6 and the recovery figures' flights
    return {
        r.name: Outcome(r.name, {}, "finished", None, {}, {}, 0.0, telemetry=telemetry(i)) for i, r in enumerate(runs)
    }


def sweeps() -> list[env.Sweep]:
    out = env.make_sweeps(quick=True)
    for s in out:
        for i, m in enumerate(s.grid):
            s.points[m] = env.Point(m, f"{s.key}/{m}", i % 3 != 2, [], 0.05 * (i + 1), 0.01 * (i + 1), 0, 0, 0.0)
    return out


@cache
def figure_makers() -> dict:
    """pipeline's figure makers over the made-up data: key -> () -> Figure (each call draws anew;
    the data, whose envelope bounds take seconds, are made once)."""
    from quadftc.control.config import ControllerConfig
    from quadftc.reproduce.pipeline import _figure_makers

    cfg = ControllerConfig.paper()
    ss = sweeps()
    bounds = {s.key: env.bounds_for(s, cfg) for s in ss}
    return _figure_makers(outcomes(), ss, bounds, env.Tolerance(), FAR_STARTS_QUICK, cfg)
