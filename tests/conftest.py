"""Shared fixtures. Plant: the built-in Quadrotor FMU, built once per session into a temporary
cache (never the source tree, never the user's cache)."""

from __future__ import annotations

from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def fmu_cache(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("fmu-cache")


@pytest.fixture(scope="session")
def quadrotor_fmu(fmu_cache) -> Path:
    from service.plant.build import build_model, quadrotor_spec

    return build_model(quadrotor_spec(), cache=fmu_cache)
