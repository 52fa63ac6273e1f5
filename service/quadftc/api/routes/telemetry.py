"""A run's data: every inner-step sample (JSON pages, CSV or MCAP), its events, its MPC solves, and
the live stream of all three (WebSocket or server-sent events)."""

from __future__ import annotations

import asyncio
import contextlib
import io
import json
from collections.abc import AsyncGenerator, AsyncIterator, Iterator
from typing import Annotated, Literal

from fastapi import APIRouter, Depends, HTTPException, Query, Request, Response, WebSocket, WebSocketException, status
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import StreamingResponse
from fastapi.sse import EventSourceResponse, ServerSentEvent
from pydantic import BaseModel, Field

from quadftc.api.deps import Manager
from quadftc.api.errors import NotFound
from quadftc.api.runs import RunManager
from quadftc.api.schemas import (
    MAX_STEP,
    EventPublic,
    MpcSolve,
    MpcStats,
    RunPublic,
    TelemetryPage,
    problems,
    row_json,
)
from quadftc.api.streams import StreamHub, Subscription, TooManyStreams
from quadftc.export import MEDIA_TYPES, RunLog, write_run
from quadftc.sim.core import LIVE_STATUSES
from quadftc.sim.telemetry import COLUMN_INFO, COLUMNS, INDEX, Telemetry
from quadftc.store.sqlite import finite_json

router = APIRouter(prefix="/runs/{run_id}", tags=["telemetry"], responses=problems(404, 422))
columns_router = APIRouter(tags=["telemetry"])


class TelemetryColumn(BaseModel):
    name: str
    unit: str = Field(description="SI unit ('1': a count, a flag or dimensionless)")
    meaning: str


@columns_router.get("/telemetry/columns", response_model=list[TelemetryColumn])
def telemetry_columns() -> list[dict[str, str]]:
    """The telemetry's data dictionary: every column of a run's rows, in order, with its unit and meaning."""
    return [{"name": name, **COLUMN_INFO[name]} for name in COLUMNS]


DEFAULT_PAGE = 1000
MAX_PAGE = 10_000
CSV_CHUNK = 5000

Start = Annotated[int, Query(ge=0, le=MAX_STEP, description="first step k")]
Limit = Annotated[
    int | None,
    Query(ge=1, le=MAX_STEP, description=f"rows (JSON: default {DEFAULT_PAGE}, at most {MAX_PAGE}; CSV: default all)"),
]
Every = Annotated[int, Query(ge=1, le=1000, description="stream every n-th inner step only")]


@router.get(
    "/telemetry",
    response_model=TelemetryPage,
    responses={
        200: {
            "content": {
                "text/csv": {"schema": {"type": "string"}},
                MEDIA_TYPES["mcap"]: {"schema": {"type": "string", "format": "binary"}},
            },
            "description": "a JSON page, CSV with one header line (the column names), or an MCAP file "
            "(Foxglove: the 3D path, every column as plots, events as log messages)",
        }
    },
)
def telemetry(
    run_id: str,
    manager: Manager,
    start: Start = 0,
    limit: Limit = None,
    format: Literal["json", "csv", "mcap"] = "json",
) -> Response:
    """Every inner-step sample of the run (COLUMNS of quadftc.sim.telemetry), from step `start` on."""
    record = manager.get(run_id)  # 404 before any byte is sent
    if format == "mcap":
        return _mcap(manager, record, start, limit)
    if format == "csv":
        return StreamingResponse(
            _csv(manager, run_id, start, limit),
            media_type="text/csv",
            headers={"Content-Disposition": f'attachment; filename="{run_id}.csv"'},
        )
    limit = DEFAULT_PAGE if limit is None else limit
    if limit > MAX_PAGE:
        raise HTTPException(422, f"limit must be at most {MAX_PAGE} for JSON pages (use format=csv for more)")
    rows, total = manager.telemetry(run_id, start, start + limit)
    more = start + len(rows) < total or record["status"] in LIVE_STATUSES
    page = {
        "run_id": run_id,
        "columns": list(COLUMNS),
        "start": start,
        "count": len(rows),
        "total": total,
        "next": start + len(rows) if more else None,
        "rows": [row_json(r) for r in rows],
    }
    return Response(json.dumps(page, allow_nan=False), media_type="application/json")


def _mcap(manager: RunManager, record: dict, start: int, limit: int | None) -> Response:
    """The rows asked for, with the events of the same steps, as one MCAP file."""
    run_id = record["id"]
    stop = None if limit is None else start + limit
    rows, _ = manager.telemetry(run_id, start, stop)
    events = [e for e in manager.events(run_id) if e["k"] >= start and (stop is None or e["k"] < stop)]
    log = RunLog(
        run_id=run_id,
        rows=rows,
        events=events,
        name=record["name"],
        status=str(record["status"]),
        metrics=record.get("metrics") or {},
    )
    out = io.BytesIO()
    write_run(log, "mcap", out)
    return Response(
        out.getvalue(),
        media_type=MEDIA_TYPES["mcap"],
        headers={"Content-Disposition": f'attachment; filename="{run_id}.mcap"'},
    )


def _csv(manager: RunManager, run_id: str, start: int, limit: int | None) -> Iterator[str]:
    """CSV in chunks, each written by Telemetry.to_csv (one formatting rule: floats round-trip exactly)."""
    stop = None if limit is None else start + limit
    first = True
    while stop is None or start < stop:
        end = start + CSV_CHUNK if stop is None else min(start + CSV_CHUNK, stop)
        rows, _ = manager.telemetry(run_id, start, end)
        if len(rows) or first:
            table = Telemetry(len(rows))
            for r in rows:
                table.append(r)
            out = io.StringIO()
            table.to_csv(out)
            text = out.getvalue()
            yield text if first else text.split("\n", 1)[1]
            first = False
        if len(rows) < end - start:
            return
        start = end


@router.get("/events")
def events(
    run_id: str,
    manager: Manager,
    start: Annotated[int, Query(ge=0, le=MAX_STEP)] = 0,
    limit: Annotated[int | None, Query(ge=1, le=MAX_PAGE)] = None,
) -> list[EventPublic]:
    """The run's events (faults scheduled or injected, failures), each with the step k it takes effect."""
    return [EventPublic.model_validate(e) for e in manager.events(run_id, start, limit)]


@router.get("/mpc")
def mpc(run_id: str, manager: Manager) -> MpcStats:
    """One entry per outer-loop (MPC) solve, and the mpc_* metrics."""
    record = manager.get(run_id)
    rows, _ = manager.telemetry(run_id, 0, None)
    c = INDEX
    solves = (
        [
            MpcSolve(
                k=int(r[c["k"]]),
                t=r[c["t"]],
                success=bool(r[c["mpc_success"]]),
                iterations=finite_json(r[c["mpc_iterations"]]),
                solve_ms=finite_json(r[c["mpc_solve_ms"]]),
                fallback=bool(r[c["mpc_fallback"]]),
                relaxed=bool(r[c["mpc_relaxed"]]),
                cost=finite_json(r[c["mpc_cost"]]),
            )
            for r in rows[rows[:, c["outer"]] == 1].tolist()
        ]
        if len(rows)
        else []
    )
    metrics = record["metrics"] or {}
    return MpcStats(run_id=run_id, solves=solves, summary={k: v for k, v in metrics.items() if k.startswith("mpc_")})


# -- live streams -------------------------------------------------------------------------------


async def _messages(hub: StreamHub, sub: Subscription, manager: RunManager, run_id: str) -> AsyncGenerator[dict, None]:
    """hello (the run now), then its rows, events and final status as they happen; ends with the run.
    `sub` was taken before the snapshot: nothing between the two is missed."""
    try:
        record = await run_in_threadpool(manager.get, run_id)
        yield {"type": "hello", "run": RunPublic.from_record(record).model_dump(mode="json")}
        reported = 0
        while (message := await sub.next()) is not None:
            if sub.dropped > reported:
                reported = sub.dropped
                yield {"type": "dropped", "run_id": run_id, "total": reported}
            yield message
    finally:
        hub.unsubscribe(sub)


async def _known(manager: RunManager, run_id: str) -> None:
    try:
        await run_in_threadpool(manager.get, run_id)
    except NotFound as exc:
        raise WebSocketException(status.WS_1008_POLICY_VIOLATION, str(exc)) from None


@router.websocket("/stream")
async def stream(websocket: WebSocket, run_id: str, every: Every = 1) -> None:
    """Live rows, events and status as JSON text messages {"type": hello|row|event|status|dropped, ...};
    the server closes the socket when the run ends. A slow client loses rows (a `dropped` message says
    how many), never slows the run. History: page GET /telemetry from the hello's `k` backwards. A run
    serves a bounded number of streams (max_stream_subscribers): one more is refused before the handshake."""
    state = websocket.app.state
    await _known(state.manager, run_id)
    try:
        sub = state.hub.subscribe(run_id, every)
    except TooManyStreams as exc:
        raise WebSocketException(status.WS_1013_TRY_AGAIN_LATER, str(exc)[:120]) from None
    try:
        await websocket.accept()
    except BaseException:
        state.hub.unsubscribe(sub)
        raise
    client_gone = asyncio.ensure_future(_until_disconnect(websocket))
    messages = _messages(state.hub, sub, state.manager, run_id)
    following = None
    try:
        while True:
            following = asyncio.ensure_future(anext(messages, None))
            done, _ = await asyncio.wait({following, client_gone}, return_when=asyncio.FIRST_COMPLETED)
            if client_gone in done:
                return
            message, following = following.result(), None
            if message is None:
                break
            await websocket.send_text(json.dumps(message, allow_nan=False))
        await websocket.close()
    finally:
        client_gone.cancel()
        if following is not None:  # the generator is still running in it: end that before aclose()
            following.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await following
        await messages.aclose()
        state.hub.unsubscribe(sub)  # also when the generator never started


async def _until_disconnect(websocket: WebSocket) -> None:
    while (await websocket.receive())["type"] != "websocket.disconnect":
        pass


async def _stream_slot(run_id: str, request: Request, every: Every = 1) -> AsyncIterator[Subscription]:
    """A subscription to an existing run's stream (404 for an unknown run, 429 when it has as many
    streams as it may), given back when the response ends."""
    state = request.app.state
    await run_in_threadpool(state.manager.get, run_id)
    try:
        sub = state.hub.subscribe(run_id, every)
    except TooManyStreams as exc:
        raise HTTPException(429, str(exc)) from None
    try:
        yield sub
    finally:
        state.hub.unsubscribe(sub)


@router.get("/sse", response_class=EventSourceResponse, responses=problems(429))
async def stream_sse(
    run_id: str, request: Request, sub: Annotated[Subscription, Depends(_stream_slot)]
) -> AsyncIterator[ServerSentEvent]:
    """The live stream as server-sent events (event: hello|row|event|status|dropped, data: JSON)."""
    state = request.app.state
    async for message in _messages(state.hub, sub, state.manager, run_id):
        yield ServerSentEvent(raw_data=json.dumps(message, allow_nan=False), event=message["type"])
