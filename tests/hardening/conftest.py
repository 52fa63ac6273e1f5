"""Fixtures of the hardening tests: like tests/service, the real service on a real uvicorn socket,
never reading the developer's settings file or QUADFTC_* environment."""

from __future__ import annotations

import pytest
from tests.service.helpers import running_server


@pytest.fixture(scope="module")
def service(tmp_path_factory):
    """An open service (no token) for the tests of one module."""
    with running_server(tmp_path_factory.mktemp("hardening-data")) as (url, _):
        yield url
