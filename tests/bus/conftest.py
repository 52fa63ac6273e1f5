"""Bus-test fixtures: real Zenoh sessions on loopback (explicit tcp endpoints on free ports,
multicast scouting off), child processes that are always reaped."""

from __future__ import annotations

import multiprocessing as mp
import sys
from pathlib import Path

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
