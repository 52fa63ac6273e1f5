"""Bus-test fixtures: child processes that are always reaped (the Zenoh session fixtures `endpoint`
and `pair` are in the root conftest, shared with tests/hardening)."""

from __future__ import annotations

import multiprocessing as mp

import pytest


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
