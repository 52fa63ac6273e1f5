"""Bus-test fixtures: real Zenoh sessions on loopback (explicit tcp endpoints on free ports,
multicast scouting off), child processes that are always reaped."""

from __future__ import annotations

import multiprocessing as mp
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from service.bus.session import (  # noqa: E402
    BusConfig,
    loopback_endpoint,
    loopback_peer,
    open_session,
)


@pytest.fixture
def endpoint() -> str:
    return loopback_endpoint()


@pytest.fixture
def pair(endpoint):
    """Two peer sessions: the first listens on `endpoint`, the second connects to it."""
    a = open_session(BusConfig(listen=(endpoint,)))
    b = open_session(loopback_peer(endpoint))
    try:
        yield a, b
    finally:
        b.close()
        a.close()


@pytest.fixture
def spawn():
    """Start a function in a fresh interpreter (multiprocessing spawn); killed at teardown."""
    ctx = mp.get_context("spawn")
    procs = []

    def start(target, *args):
        proc = ctx.Process(target=target, args=args, daemon=True)
        proc.start()
        procs.append(proc)
        return proc

    yield start
    for proc in procs:
        if proc.is_alive():
            proc.kill()
        proc.join(timeout=10)


def state_vector(s) -> np.ndarray:
    return np.concatenate(([s.k, s.t], s.p, s.v, s.q, s.omega, [s.thrust], s.torque, [s.sigma_T], s.sigma_tau,
                           [s.sigma_T0], s.sigma_tau0, [s.mass]))


def assert_same_flight(states_a, states_b) -> None:
    """Bit-for-bit the same samples (NaN where both have NaN)."""
    assert len(states_a) == len(states_b)
    a = np.stack([state_vector(s) for s in states_a])
    b = np.stack([state_vector(s) for s in states_b])
    same = (a == b) | (np.isnan(a) & np.isnan(b))
    where = int(np.argwhere(~same)[0][0]) if not same.all() else "? (NaN payloads differ)"
    assert a.tobytes() == b.tobytes(), f"first difference at k = {where}"
