"""Plants: the built-in FMU, uploaded FMUs (with a variable mapping) and, later, remote plant nodes."""

from __future__ import annotations

from fastapi import APIRouter, Response

from quadftc.api.deps import Authorized, Manager, Plants, UploadsEnabled
from quadftc.api.schemas import PlantCreate, PlantPublic, problems

router = APIRouter(prefix="/plants", tags=["plants"], responses=problems(400, 401, 403, 404, 409, 413, 422))


@router.get("")
def list_plants(plants: Plants) -> list[PlantPublic]:
    return [PlantPublic.model_validate(p) for p in plants.list()]


@router.get("/{plant_id}")
def get_plant(plant_id: str, plants: Plants) -> PlantPublic:
    return PlantPublic.model_validate(plants.get(plant_id))


@router.post("", status_code=201, dependencies=[UploadsEnabled, Authorized])
def upload_plant(body: PlantCreate, plants: Plants) -> PlantPublic:
    """Upload an FMI 2.0 co-simulation FMU (base64) with its mapping. It is accepted only once its archive
    is sound, its model description validates and the plant runner loads it with the mapping (422 with the
    reasons otherwise). Refused unless the service has a token: an FMU is native code."""
    return PlantPublic.model_validate(plants.create(body))


@router.delete("/{plant_id}", status_code=204, dependencies=[Authorized])
def delete_plant(plant_id: str, plants: Plants, manager: Manager) -> Response:
    plants.delete(plant_id, in_use=manager.uses_plant(plant_id))
    return Response(status_code=204)
