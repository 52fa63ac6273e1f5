"""Fixtures of the security tests: the real service on a real uvicorn socket (tests/service's helper),
attacked from outside as a web page or another local process would."""

from __future__ import annotations

import pytest
from tests.service.helpers import TOKEN, running_server


@pytest.fixture(scope="module")
def open_service(tmp_path_factory):
    """A service without a token (the default a newcomer runs)."""
    with running_server(tmp_path_factory.mktemp("open")) as (url, _):
        yield url


@pytest.fixture(scope="module")
def locked_service(tmp_path_factory):
    """A service with a token."""
    with running_server(tmp_path_factory.mktemp("locked"), token=TOKEN) as (url, server):
        yield url, server
