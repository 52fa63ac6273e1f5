"""Fixtures: the real service on a real uvicorn socket (ephemeral port), flying the real engine."""

from __future__ import annotations

import pytest
from tests.service.helpers import running_server


@pytest.fixture(scope="session")
def service(tmp_path_factory):
    """One open service (no token) shared by the tests that need no special settings."""
    with running_server(tmp_path_factory.mktemp("service-data")) as (url, _):
        yield url
