"""Helpers of the view and dashboard tests."""

from __future__ import annotations

import time

import numpy as np

from quadftc.sim.telemetry import INDEX, span

INJECT_AT_K = 400  # the test flight's injected fault: rotor 2 down to 95 % at step 400 (t = 8 s)


def wait_for(predicate, timeout: float = 10.0, what: str = "condition", poll: float = 0.05, page=None):
    """Wait on an event (polled), failing with `what` after `timeout` seconds. With a Playwright `page`,
    wait through it: its sync API delivers browser events (console, ...) only while it is called."""
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        if page is not None:
            page.wait_for_timeout(poll * 1e3)
        else:
            time.sleep(poll)


def p_at(rows: np.ndarray, k: int) -> np.ndarray:
    i = int(np.flatnonzero(rows[:, INDEX["k"]] == k)[0])
    return rows[i, span("p")]
