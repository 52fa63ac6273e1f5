"""Plants: the built-in FMU, uploaded FMUs (with a variable mapping) and, later, remote plant nodes."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

from fastapi import APIRouter, HTTPException, Request, Response
from fastapi.concurrency import run_in_threadpool
from fastapi.exceptions import RequestValidationError
from pydantic import ValidationError

from quadftc.api.deps import AppSettings, Authorized, Manager, Plants, UploadsEnabled
from quadftc.api.plants import FMU_FILE
from quadftc.api.schemas import PlantCreate, PlantMeta, PlantPublic, problems

router = APIRouter(prefix="/plants", tags=["plants"], responses=problems(400, 401, 403, 404, 409, 413, 415, 422))


@router.get("")
def list_plants(plants: Plants) -> list[PlantPublic]:
    return [PlantPublic.model_validate(p) for p in plants.list()]


@router.get("/{plant_id}")
def get_plant(plant_id: str, plants: Plants) -> PlantPublic:
    return PlantPublic.model_validate(plants.get(plant_id))


def _inline(schema: dict) -> dict:
    """A model's JSON schema with its nested models written in place: pydantic puts them under a
    local `$defs`, which OpenAPI viewers do not resolve inside a hand-written request body
    (ReDoc fails on the whole page)."""
    defs = schema.pop("$defs", {})

    def walk(node):
        if isinstance(node, dict):
            ref = node.get("$ref", "")
            if ref.startswith("#/$defs/"):
                return walk(dict(defs[ref.removeprefix("#/$defs/")]))
            return {k: walk(v) for k, v in node.items()}
        if isinstance(node, list):
            return [walk(v) for v in node]
        return node

    return walk(schema)


_UPLOAD_FORMS = {
    "application/json": {"schema": _inline(PlantCreate.model_json_schema())},
    "application/octet-stream": {"schema": {"type": "string", "format": "binary"}},
}
_STREAM_PARAMS = [
    {"name": "name", "in": "query", "required": False, "schema": PlantMeta.model_json_schema()["properties"]["name"]},
    {
        "name": "mapping",
        "in": "query",
        "required": False,
        "description": "the mapping as JSON text (application/octet-stream uploads)",
        "schema": {"type": "string"},
    },
    {
        "name": "vehicle",
        "in": "query",
        "required": False,
        "description": 'the vehicle\'s stated parameters as JSON text, e.g. {"m": 2.75, "T_max": 9.0}',
        "schema": {"type": "string"},
    },
]


@router.post(
    "",
    status_code=201,
    dependencies=[UploadsEnabled, Authorized],
    openapi_extra={"requestBody": {"required": True, "content": _UPLOAD_FORMS}, "parameters": _STREAM_PARAMS},
)
async def upload_plant(request: Request, plants: Plants, settings: AppSettings) -> PlantPublic:
    """Upload an FMI 2.0 co-simulation FMU with its mapping, either as the file itself
    (`Content-Type: application/octet-stream`, `?name=...&mapping=<JSON>&vehicle=<JSON>`), streamed to disk, or as JSON
    with the file in base64 (`fmu_base64`). It is accepted only once its archive is sound and within the
    unpacked budget, its model description validates and the plant runner loads it with the mapping (422
    with the reasons otherwise). Refused unless the service has a token: an FMU is native code."""
    kind = request.headers.get("content-type", "").partition(";")[0].strip().lower()
    if kind == "application/octet-stream":
        meta = _stream_meta(request)
        plant_id, folder = plants.new_folder()
        try:
            await receive_file(request, folder / FMU_FILE, settings.max_upload_bytes)
        except BaseException:
            shutil.rmtree(folder, ignore_errors=True)
            raise
        record = await run_in_threadpool(plants.accept, plant_id, folder, meta.name, meta.mapping, meta.stated())
    elif kind in ("application/json", ""):
        body = _json_body(await request.body())
        record = await run_in_threadpool(plants.create, body)
    else:
        raise HTTPException(415, f"an FMU upload is application/octet-stream or application/json, not {kind!r}")
    return PlantPublic.model_validate(record)


def _stream_meta(request: Request) -> PlantMeta:
    meta: dict[str, object] = {"name": request.query_params.get("name")}
    for name in ("mapping", "vehicle"):  # JSON text in the query
        raw = request.query_params.get(name)
        try:
            meta[name] = None if raw is None else json.loads(raw)
        except ValueError as exc:
            raise RequestValidationError([{"loc": ("query", name), "msg": str(exc)}]) from None
    try:
        return PlantMeta.model_validate(meta)
    except ValidationError as exc:
        raise RequestValidationError(_errors(exc, "query")) from None


def _json_body(raw: bytes) -> PlantCreate:
    try:
        return PlantCreate.model_validate_json(raw)
    except ValidationError as exc:
        raise RequestValidationError(_errors(exc, "body")) from None


def _errors(exc: ValidationError, where: str) -> list[dict]:
    """pydantic's errors where FastAPI would put them, without the input (it may be the whole upload,
    and bytes that are not text)."""
    return [{"type": e["type"], "loc": (where, *e["loc"]), "msg": e["msg"]} for e in exc.errors()]


async def receive_file(request: Request, path: Path, limit: int) -> None:
    """The request body written to `path` (0600) as it arrives, chunk by chunk; 413 past `limit` bytes."""
    size = 0
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "wb") as f:
        async for chunk in request.stream():
            size += len(chunk)
            if size > limit:
                raise HTTPException(413, f"the FMU is larger than the {limit} byte upload limit")
            f.write(chunk)
    if size == 0:
        raise HTTPException(422, "the upload is empty: the body must be the .fmu file")


@router.delete("/{plant_id}", status_code=204, dependencies=[Authorized])
def delete_plant(plant_id: str, plants: Plants, manager: Manager) -> Response:
    plants.delete(plant_id, in_use=manager.uses_plant(plant_id))
    return Response(status_code=204)
