"""Campaigns in the service: accepted from POST /api/campaigns, flown one after the other in a
thread of their own on the Dask engine (an embedded local cluster, or the scheduler the settings
name), kept as folders under the data directory (results, figures, summary.json), so that they
outlive the service and a restarted service lists them again."""

from __future__ import annotations

import json
import queue
import threading
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from quadftc.api.errors import Invalid, NotFound
from quadftc.api.plants import PlantRegistry
from quadftc.api.schemas import BUILTIN_PLANT
from quadftc.api.settings import Settings
from quadftc.campaign.results import CSV, PARQUET
from quadftc.campaign.run import SUMMARY, PlantPaths, run_campaign
from quadftc.campaign.spec import BUILT_IN_PLANT, Campaign, count, flights, parse
from quadftc.sim.scenario import VehicleSpec

STATE_FILE = "state.json"
ID_LENGTH = 12


class _Stop(Exception):
    """Raised from the progress callback: the service is shutting down."""


@dataclass
class Entry:
    id: str
    name: str
    folder: Path
    created_utc: float
    status: str = "queued"  # queued, running, finished, failed, stopped
    done: int = 0
    total: int = 0
    error: str | None = None
    campaign: Campaign | None = field(default=None, repr=False)
    plant: PlantPaths | None = field(default=None, repr=False)

    def public(self) -> dict[str, Any]:
        summary = _read_json(self.folder / SUMMARY) if self.status == "finished" else None
        return {
            "id": self.id,
            "name": self.name,
            "status": self.status,
            "progress": {"done": self.done, "total": self.total},
            "error": self.error,
            "created_utc": self.created_utc,
            "summary": summary,
            "results_url": f"/api/campaigns/{self.id}/results" if summary else None,
            "figures": [f"/api/campaigns/{self.id}/figures/{n}" for n in (summary or {}).get("figures", [])],
        }

    def save(self) -> None:
        state = {k: getattr(self, k) for k in ("id", "name", "created_utc", "status", "done", "total", "error")}
        (self.folder / STATE_FILE).write_text(json.dumps(state) + "\n", encoding="utf-8")


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


class CampaignManager:
    def __init__(self, settings: Settings, plants: PlantRegistry):
        self.settings = settings
        self.plants = plants
        self.root = settings.data_dir / "campaigns"
        self.root.mkdir(parents=True, exist_ok=True)
        self._lock = threading.Lock()
        self._entries: dict[str, Entry] = self._load()
        self._queue: queue.Queue[Entry | None] = queue.Queue()
        self._stopping = threading.Event()
        self._thread = threading.Thread(target=self._work, name="campaigns", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stopping.set()
        self._queue.put(None)
        self._thread.join(self.settings.shutdown_timeout_s)

    def _load(self) -> dict[str, Entry]:
        """The campaigns of earlier services; one that was still flying ended with that service."""
        entries = {}
        for state_file in sorted(self.root.glob(f"*/{STATE_FILE}")):
            state = _read_json(state_file)
            if not isinstance(state, dict) or "id" not in state:
                continue
            entry = Entry(folder=state_file.parent, **state)
            if entry.status in ("queued", "running"):
                entry.status, entry.error = "stopped", "the service stopped before the campaign ended"
            entries[entry.id] = entry
        return entries

    def create(self, body: dict[str, Any]) -> dict[str, Any]:
        """Check the campaign (every flight, the plant) and queue it; Invalid says what is wrong."""
        try:
            c = parse(body)
            n = count(c)
            if n > self.settings.max_campaign_flights:
                limit = self.settings.max_campaign_flights
                raise ValueError(f"the campaign has {n} flights; this service takes at most {limit}")
            flights(c)
        except ValueError as exc:
            raise Invalid(str(exc)) from None
        plant = self._plant(c)
        entry = Entry(uuid.uuid4().hex[:ID_LENGTH], c.name, Path(), time.time(), total=n, campaign=c, plant=plant)
        entry.folder = self.root / entry.id
        entry.folder.mkdir(parents=True)
        entry.save()
        with self._lock:
            self._entries[entry.id] = entry
        self._queue.put(entry)
        return entry.public()

    def _plant(self, c: Campaign) -> PlantPaths | None:
        """The campaign's plant by id: the built-in one (None), or an uploaded FMU."""
        if not isinstance(c.plant, str):
            raise Invalid("a campaign sent to the service names its plant by id (see GET /api/plants), not by file")
        if c.plant in (BUILT_IN_PLANT, BUILTIN_PLANT):
            return None
        ref = self.plants.ref(c.plant)
        if ref.fmu_path is None:
            raise Invalid(f"plant {c.plant!r} is a remote plant node; a campaign flies an FMU on its workers")
        vehicle = None if ref.vehicle is None else VehicleSpec.model_validate(ref.vehicle)
        why = None if vehicle is None else vehicle.hover_refusal()
        if why is not None:
            raise Invalid(f"plant {ref.name}: {why}")
        return PlantPaths(Path(ref.fmu_path), None if ref.mapping is None else Path(ref.mapping), vehicle)

    def list(self) -> list[dict[str, Any]]:
        with self._lock:
            entries = sorted(self._entries.values(), key=lambda e: e.created_utc, reverse=True)
        return [e.public() for e in entries]

    def get(self, campaign_id: str) -> Entry:
        with self._lock:
            entry = self._entries.get(campaign_id)
        if entry is None:
            raise NotFound(f"unknown campaign {campaign_id!r}")
        return entry

    def results_file(self, campaign_id: str) -> Path:
        entry = self.get(campaign_id)
        for name in (PARQUET, CSV):
            if entry.status == "finished" and (entry.folder / name).is_file():
                return entry.folder / name
        raise NotFound(f"campaign {campaign_id} has no results yet (status {entry.status})")

    def figure_file(self, campaign_id: str, name: str) -> Path:
        entry = self.get(campaign_id)
        summary = _read_json(entry.folder / SUMMARY) or {}
        if name not in summary.get("figures", []):  # only the names it made: no path from the request
            raise NotFound(f"campaign {campaign_id} has no figure {name!r}")
        return entry.folder / name

    def _work(self) -> None:
        while not self._stopping.is_set():
            entry = self._queue.get()
            if entry is None:
                return
            self._fly(entry)

    def _fly(self, entry: Entry) -> None:
        def progress(done: int, total: int) -> None:
            if self._stopping.is_set():
                raise _Stop
            entry.done, entry.total = done, total

        entry.status = "running"
        entry.save()
        try:
            assert entry.campaign is not None
            run_campaign(
                entry.campaign,
                entry.folder,
                scheduler=self.settings.campaign_scheduler,
                workers=self.settings.campaign_workers,
                progress=False,
                on_progress=progress,
                plant=entry.plant,
            )
            entry.status = "finished"
        except _Stop:
            entry.status, entry.error = "stopped", "the service stopped before the campaign ended"
        except OSError:  # its text would name the service's own files
            entry.status, entry.error = "failed", "a file of the campaign could not be read or written"
        except Exception as exc:  # the service goes on; the campaign says why it failed
            entry.status, entry.error = "failed", f"{type(exc).__name__}: {exc}"
        entry.save()
