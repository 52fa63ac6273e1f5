"""Runs: create, list, get, stop, delete."""

from __future__ import annotations

from fastapi import APIRouter, Response
from fastapi.concurrency import run_in_threadpool

from quadftc.api.deps import Authorized, Manager
from quadftc.api.schemas import RunCreate, RunPublic, problems

router = APIRouter(prefix="/runs", tags=["runs"], responses=problems(400, 401, 404, 409, 413, 422))

_CREATE_PROBLEMS = problems(507)


@router.post("", status_code=201, dependencies=[Authorized], responses=_CREATE_PROBLEMS)
def create_run(body: RunCreate, manager: Manager) -> RunPublic:
    """Start a run: a preset (`{"scenario": "paper-fault"}`) or a full `spec`, with optional overrides."""
    return RunPublic.from_record(manager.create(body))


@router.get("")
def list_runs(manager: Manager) -> list[RunPublic]:
    """Every run, live or ended, oldest first."""
    return [RunPublic.from_record(r) for r in manager.list()]


@router.get("/{run_id}")
async def get_run(run_id: str, manager: Manager) -> RunPublic:
    """Status, sim time and metrics (live while flying, final once ended)."""
    # A live run answers from memory on the event loop: no thread hop, which matters while a
    # lock-step run keeps the interpreter busy; an ended run is read from the database in a thread.
    record = manager.get_live(run_id)
    if record is None:
        record = await run_in_threadpool(manager.get, run_id)
    return RunPublic.from_record(record)


@router.post("/{run_id}/stop", dependencies=[Authorized])
def stop_run(run_id: str, manager: Manager) -> RunPublic:
    """End a live run; it keeps its data and ends as `stopped`."""
    return RunPublic.from_record(manager.stop(run_id))


@router.delete("/{run_id}", status_code=204, dependencies=[Authorized])
def delete_run(run_id: str, manager: Manager) -> Response:
    """Delete a run and all its data (a live run is stopped first)."""
    manager.delete(run_id)
    return Response(status_code=204)
