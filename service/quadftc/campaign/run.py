"""Flying a campaign: expand it, ship its files, fly what is not yet flown, write the results,
the figures and summary.json into its output folder."""

from __future__ import annotations

import hashlib
import json
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from quadftc.campaign import figures, results
from quadftc.campaign.cluster import DaskEngine
from quadftc.campaign.flight import FlightTask, fly_task
from quadftc.campaign.progress import Bar
from quadftc.campaign.shipping import plugin_for, shipped_name
from quadftc.campaign.spec import Campaign, Flight, PlantFile, flights
from quadftc.sim.scenario import VehicleSpec
from quadftc.sim.status import RunStatus

SUMMARY = "summary.json"
# Flights that flew their course: a lost vehicle is a result of the campaign, not a failure of it.
FLOWN = (RunStatus.finished.value, RunStatus.lost.value)
CAMPAIGN_COPY = "campaign.json"
Progress = Callable[[int, int], None]  # (flights done, flights in all)


@dataclass(frozen=True)
class PlantPaths:
    fmu: Path
    mapping: Path | None = None
    vehicle: VehicleSpec | None = None  # the vehicle every flight's controller models; None: the spec's

    def files(self) -> list[Path]:
        return [self.fmu] + ([self.mapping] if self.mapping else [])


def plant_paths(c: Campaign, base_dir: Path) -> PlantPaths:
    """The campaign's plant files here (a file of one's own relative to the campaign file)."""
    if isinstance(c.plant, PlantFile):
        from quadftc.plant.runner import vehicle_parameters

        fmu, mapping = base_dir / c.plant.fmu, base_dir / c.plant.mapping if c.plant.mapping else None
        # the vehicle the FMU flies (its mapped Table 1 parameters), which every flight then models
        from_fmu, set_by_mapping = vehicle_parameters(fmu, mapping)
        return PlantPaths(fmu, mapping, VehicleSpec.of(from_fmu, set_by_mapping, given_by="fmu"))
    if c.plant != "quadrotor":
        raise ValueError(f"unknown plant {c.plant!r}: 'quadrotor' (built-in), or a table {{fmu, mapping}}")
    from quadftc.plant.build import default_fmu

    return PlantPaths(Path(default_fmu()))


def tasks(c: Campaign, todo: list[Flight], plant: PlantPaths) -> list[FlightTask]:
    fmu, mapping = shipped_name(plant.fmu), shipped_name(plant.mapping) if plant.mapping else None
    out = []
    for f in todo:
        spec = f.spec if plant.vehicle is None else f.spec.with_overrides(vehicle=plant.vehicle)
        spec_json = spec.model_dump_json()
        key = hashlib.sha256(f"{spec_json}|{fmu}|{mapping}|{c.transport}".encode()).hexdigest()[:20]
        out.append(FlightTask(f.index, key, spec_json, c.transport, fmu, mapping))
    return out


def varied_columns(all_flights: list[Flight]) -> list[str]:
    """The value columns that take more than one value (what a map can be drawn over)."""
    rows = [results.value_columns(f.values) for f in all_flights]
    names = list(dict.fromkeys(k for r in rows for k in r))
    return [n for n in names if len({json.dumps(r.get(n)) for r in rows}) > 1]


def run_campaign(
    c: Campaign,
    out: str | Path,
    base_dir: str | Path = ".",
    engine: DaskEngine | None = None,
    scheduler: str | None = None,
    workers: int | None = None,
    progress: bool = True,
    on_progress: Progress | None = None,
    plant: PlantPaths | None = None,
) -> dict[str, Any]:
    """Fly the campaign into `out` (resuming what a previous run there finished); its summary.
    With `engine`, flies on it (and leaves it open); else starts one (scheduler, workers). `plant`
    replaces the campaign's own plant files (the service's uploaded plants); `on_progress` may
    raise to stop the campaign (the flights finished so far stay in flights.jsonl)."""
    t0 = time.perf_counter()
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / CAMPAIGN_COPY).write_text(c.model_dump_json(indent=2) + "\n", encoding="utf-8")
    all_flights = flights(c)
    plant = plant or plant_paths(c, Path(base_dir))
    all_tasks = tasks(c, all_flights, plant)
    log = results.ResultLog(folder)
    kept = log.finished(t.key for t in all_tasks)
    todo = [t for t in all_tasks if t.key not in kept]
    own = engine is None
    engine = engine or DaskEngine(scheduler=scheduler, workers=workers)
    try:
        flown = _fly(engine, c, all_flights, todo, plant, log, len(kept), progress, on_progress)
        engine_info = engine.describe()
    finally:
        if own:
            engine.close()
    rows = list(kept.values()) + flown
    return _finish(c, folder, all_flights, rows, len(flown), engine_info, time.perf_counter() - t0)


def _fly(
    engine: DaskEngine,
    c: Campaign,
    all_flights: list[Flight],
    todo: list[FlightTask],
    plant: PlantPaths,
    log: results.ResultLog,
    already: int,
    progress: bool,
    on_progress: Progress | None,
) -> list[dict[str, Any]]:
    total = len(all_flights)
    bar = Bar(progress, c.name)
    bar.grow(total, c.name)
    bar.tick(already)
    flown: list[dict[str, Any]] = []
    if on_progress:
        on_progress(already, total)
    try:
        if todo:
            engine.ship(plugin_for(plant.files(), [all_flights[t.index].spec for t in todo]))
        for task, got in engine.map_unordered(fly_task, todo):
            row = results.flat_row(all_flights[task.index].values, got if isinstance(got, dict) else _lost(task, got))
            log.append(row)
            flown.append(row)
            bar.tick()
            if on_progress:
                on_progress(already + len(flown), total)
    finally:
        bar.close()
    return flown


def _lost(task: FlightTask, exc: BaseException) -> dict[str, Any]:
    """The row of a flight whose worker died under it (every time the scheduler tried)."""
    return {
        "flight": task.index,
        "key": task.key,
        "status": "error",
        "error": f"{type(exc).__name__}: {exc}",
        "wall_s": None,
        "worker": None,
        "metrics": {},
        "outcome": "lost",
        "outcome_reason": "the flight raised an error",
    }


def _finish(
    c: Campaign,
    folder: Path,
    all_flights: list[Flight],
    rows: list[dict[str, Any]],
    flown: int,
    engine_info: dict[str, Any],
    wall_s: float,
) -> dict[str, Any]:
    table = results.write_table(folder, rows)
    made = figures.draw(folder, rows, varied_columns(all_flights), list(c.maps))
    walls = [r["wall_s"] for r in rows[-flown:] if r.get("wall_s")] if flown else []
    summary = {
        "name": c.name,
        "flights": len(rows),
        "flown": flown,
        "resumed": len(rows) - flown,
        "failed": sum(r["status"] not in FLOWN for r in rows),
        "outcomes": dict(Counter(r["outcome"] for r in rows)),
        "wall_s": wall_s,
        "flights_per_s": flown / wall_s if wall_s > 0 else None,
        "flight_wall_s_mean": sum(walls) / len(walls) if walls else None,
        "engine": {**engine_info, "transport": c.transport},
        "results": table.name,
        "figures": made,
    }
    (folder / SUMMARY).write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    return summary
