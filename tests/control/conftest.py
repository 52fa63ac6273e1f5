"""Controller-test fixtures. The MPC's compiled solver goes to a per-session temporary cache
(never the source tree, never the user's cache)."""

from __future__ import annotations

import os

import pytest


@pytest.fixture(scope="session", autouse=True)
def mpc_cache(tmp_path_factory):
    folder = tmp_path_factory.mktemp("quadftc-cache")
    old = os.environ.get("QUADFTC_CACHE")
    os.environ["QUADFTC_CACHE"] = str(folder)
    yield folder
    if old is None:
        os.environ.pop("QUADFTC_CACHE", None)
    else:
        os.environ["QUADFTC_CACHE"] = old
