"""Faults: inject one into a live run, now or at a sim time."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Body

from quadftc.api.deps import Authorized, Manager
from quadftc.api.schemas import EventPublic, problems
from quadftc.sim.scenario import FaultSpec

router = APIRouter(prefix="/runs/{run_id}/faults", tags=["faults"], responses=problems(400, 401, 404, 409, 413, 422))

FAULT_KINDS = ("rotor_loe", "rotor_bias", "wrench", "gust", "mass_rate", "clear")


@router.post("", status_code=201, dependencies=[Authorized])
def inject_fault(run_id: str, fault: Annotated[FaultSpec, Body()], manager: Manager) -> EventPublic:
    """Schedule a fault at `at_s` (sim time, s) or, with `at_s: null`, at the next step. The answer is the
    event, with the step `k` and time `t` at which the fault takes effect. A real-time run computes a few
    steps before they are due: there the next step may come a few after the last one shown, and a fault
    asked for a step already computed takes effect at the first one not (`requested_t` then says what
    was asked). A fault before the last step shown is refused (422)."""
    return EventPublic.model_validate(manager.add_fault(run_id, fault))


@router.get("")
def list_faults(run_id: str, manager: Manager) -> list[EventPublic]:
    """The run's fault events (scheduled by its scenario or injected)."""
    return [EventPublic.model_validate(e) for e in manager.events(run_id) if e["kind"] in FAULT_KINDS]
