"""Fixtures of the hardening tests: like tests/service, the real service on a real uvicorn socket,
never reading the developer's settings file or QUADFTC_* environment."""

from __future__ import annotations

import sys
from pathlib import Path

import httpx
import pytest

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:  # make `tests.service.helpers` importable however pytest is started
    sys.path.insert(0, str(ROOT))

from tests.service.helpers import running_server  # noqa: E402




@pytest.fixture(scope="module")
def service(tmp_path_factory):
    """An open service (no token) for the tests of one module."""
    with running_server(tmp_path_factory.mktemp("hardening-data")) as (url, _):
        yield url


@pytest.fixture
def client(service):
    with httpx.Client(base_url=service, timeout=60) as c:
        yield c
