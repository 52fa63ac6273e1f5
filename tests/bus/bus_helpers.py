"""Helpers shared by the bus tests (a plain module: `from conftest import ...` would depend on
which of the repository's conftest.py files Python saw last)."""

from __future__ import annotations

import numpy as np


def state_vector(s) -> np.ndarray:
    return np.concatenate(
        (
            [s.k, s.t],
            s.p,
            s.v,
            s.q,
            s.omega,
            [s.thrust],
            s.torque,
            [s.sigma_T],
            s.sigma_tau,
            [s.sigma_T0],
            s.sigma_tau0,
            [s.mass],
        )
    )


def assert_same_flight(states_a, states_b) -> None:
    """Bit-for-bit the same samples (NaN where both have NaN)."""
    assert len(states_a) == len(states_b)
    a = np.stack([state_vector(s) for s in states_a])
    b = np.stack([state_vector(s) for s in states_b])
    same = (a == b) | (np.isnan(a) & np.isnan(b))
    where = int(np.argwhere(~same)[0][0]) if not same.all() else "? (NaN payloads differ)"
    assert a.tobytes() == b.tobytes(), f"first difference at k = {where}"
