"""Campaigns: many flights over grids and draws of faults (the `quadftc campaign` file as JSON),
their progress, summary, results table and figures."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Body, Depends, Request
from fastapi.responses import FileResponse

from quadftc.api.campaigns import CampaignManager
from quadftc.api.deps import Authorized
from quadftc.api.schemas import problems


def _campaigns(request: Request) -> CampaignManager:
    return request.app.state.campaigns


Campaigns = Annotated[CampaignManager, Depends(_campaigns)]
router = APIRouter(prefix="/campaigns", tags=["campaigns"], responses=problems(400, 401, 404, 413, 422))
MEDIA = {".parquet": "application/vnd.apache.parquet", ".csv": "text/csv"}


@router.post("", status_code=202, dependencies=[Authorized])
def create_campaign(campaigns: Campaigns, body: Annotated[dict[str, Any], Body()]) -> dict[str, Any]:
    """Queue a campaign: the same keys as a `quadftc campaign` file, as JSON, the plant by id
    (GET /api/plants). Every flight is checked first (422 with the reason)."""
    return campaigns.create(body)


@router.get("")
def list_campaigns(campaigns: Campaigns) -> list[dict[str, Any]]:
    return campaigns.list()


@router.get("/{campaign_id}")
def get_campaign(campaign_id: str, campaigns: Campaigns) -> dict[str, Any]:
    """Status, progress (flights done of all), and once finished the summary and the links."""
    return campaigns.get(campaign_id).public()


@router.get("/{campaign_id}/results")
def get_results(campaign_id: str, campaigns: Campaigns) -> FileResponse:
    """The results table: one row per flight (Parquet, or CSV where pyarrow is absent)."""
    path = campaigns.results_file(campaign_id)
    name = f"{campaigns.get(campaign_id).name}-results{path.suffix}"
    return FileResponse(path, media_type=MEDIA[path.suffix], filename=name)


@router.get("/{campaign_id}/figures/{name}")
def get_figure(campaign_id: str, name: str, campaigns: Campaigns) -> FileResponse:
    """A figure of the summary's list: outcomes.png, map_X__Y.png (tolerance maps)."""
    return FileResponse(campaigns.figure_file(campaign_id, name), media_type="image/png")
