"""Scenarios: the Section 6 presets a run can start from."""

from __future__ import annotations

from fastapi import APIRouter

from quadftc.api.errors import NotFound
from quadftc.api.schemas import ScenarioPublic, problems
from quadftc.sim.presets import PRESETS

router = APIRouter(prefix="/scenarios", tags=["scenarios"], responses=problems(404))


@router.get("")
def list_scenarios() -> list[ScenarioPublic]:
    """The presets with their full specs (POST /api/runs takes a name or a spec)."""
    return [ScenarioPublic(name=name, description=spec.description, spec=spec) for name, spec in PRESETS.items()]


@router.get("/{name}")
def get_scenario(name: str) -> ScenarioPublic:
    spec = PRESETS.get(name)
    if spec is None:
        raise NotFound(f"unknown scenario {name!r}; presets: {', '.join(PRESETS)}")
    return ScenarioPublic(name=name, description=spec.description, spec=spec)
