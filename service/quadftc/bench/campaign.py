"""Campaign throughput on the Dask engine: flights per second with 1 and with 2 workers (the same
flights, in the same run), the scaling between them, and the engine's overhead per flight.

The flights are paper flights: the paper's spiral (30 s) with a loss of effectiveness of a drawn
rotor, of a drawn size between 10 % and none, at 15 s (sizes every rotor tolerates, so that every
flight flies its whole course). Both clusters are started and warmed up first
(every worker imports the code and builds its solver on one flight, not counted), then the same
batch flies on 1, 2, 2 and 1 workers, so that a load drifting meanwhile weighs on both alike:

  * flights_per_s_W: flights / wall time of the batch on W local workers;
  * scaling: flights_per_s_2 / flights_per_s_1 (2 cores: at most 2);
  * overhead_frac: on 1 worker, (batch wall time - the sum of the flights' own wall times, as each
    worker measured its flight) / that sum: what scheduling, shipping and results cost per flight;
  * full run only: paper_1000_wall_s, 1,000 such flights on 2 workers.
Run: quadftc bench campaign [--quick]
"""

from __future__ import annotations

import contextlib
import time
from pathlib import Path
from typing import Any

from quadftc.campaign.cluster import DaskEngine
from quadftc.campaign.flight import FlightTask, fly_task
from quadftc.campaign.run import plant_paths, tasks
from quadftc.campaign.shipping import plugin_for
from quadftc.campaign.spec import Campaign, flights, parse

FLIGHTS_QUICK, FLIGHTS_FULL, FLIGHTS_1000 = 6, 40, 1000


def paper_campaign(n: int, quick: bool = False, seed: int = 0) -> Campaign:
    """n paper flights (quick: 10 s, the fault at 5 s instead of 15 s)."""
    loe = {"kind": "rotor_loe", "rotor": {"choice": [1, 2, 3, 4]}, "effectiveness": {"random": [0.9, 1.0]}}
    c: dict = {"name": "bench-paper", "scenario": "paper-nominal", "samples": n, "seed": seed}
    if quick:
        c["duration_s"] = 10.0
    return parse({**c, "fault": [{**loe, "at_s": 5.0 if quick else 15.0}]})


def _batch(engine: DaskEngine, todo: list[FlightTask]) -> tuple[float, list[dict[str, Any]]]:
    t0 = time.perf_counter()
    rows = [got for _, got in engine.map_unordered(fly_task, todo)]
    wall = time.perf_counter() - t0
    bad = [r for r in rows if not isinstance(r, dict) or r["status"] != "finished"]
    if bad:
        raise RuntimeError(f"{len(bad)} bench flight(s) did not finish: {bad[0]}")
    return wall, rows


def _engine(workers: int, c: Campaign, warm: Campaign) -> DaskEngine:
    """A local cluster of `workers`, its files shipped and every worker warmed up."""
    plant = plant_paths(c, Path("."))
    engine = DaskEngine(workers=workers)
    engine.ship(plugin_for(plant.files(), [flights(c)[0].spec]))
    _batch(engine, tasks(warm, flights(warm), plant))
    return engine


def _figures(workers: int, walls: list[float], rows: list[dict[str, Any]]) -> dict[str, Any]:
    wall, own = sum(walls), sum(r["wall_s"] for r in rows)
    return {
        "workers": workers,
        "flights": len(rows),
        "wall_s": wall,
        "flights_per_s": len(rows) / wall,
        "flight_wall_s_mean": own / len(rows),
        "overhead_frac": (wall * workers - own) / own,
    }


def _compare(c: Campaign, warm: Campaign) -> dict[int, dict[str, Any]]:
    """The same batch on 1 and on 2 workers, in the order 1, 2, 2, 1 (both clusters up all
    along): a load that drifts while the bench runs weighs on both alike."""
    todo = tasks(c, flights(c), plant_paths(c, Path(".")))
    walls: dict[int, list[float]] = {1: [], 2: []}
    rows: dict[int, list[dict[str, Any]]] = {1: [], 2: []}
    # Closed last-opened first: a local cluster quiets distributed's logs while it is up and puts
    # back the level it found when it closes, so closing the first one first let the second one's
    # shutdown print a screenful of INFO lines.
    with contextlib.ExitStack() as stack:
        engines = {w: stack.enter_context(_engine(w, c, warm)) for w in (1, 2)}
        for w in (1, 2, 2, 1):
            wall, got = _batch(engines[w], todo)
            walls[w].append(wall)
            rows[w] += got
    return {w: _figures(w, walls[w], rows[w]) for w in (1, 2)}


def _thousand(warm: Campaign) -> float:
    c = paper_campaign(FLIGHTS_1000)
    with _engine(2, c, warm) as engine:
        wall, _ = _batch(engine, tasks(c, flights(c), plant_paths(c, Path("."))))
    return wall


def run(quick: bool = False) -> dict:
    n = FLIGHTS_QUICK if quick else FLIGHTS_FULL
    c, warm = paper_campaign(n, quick), paper_campaign(2, quick, seed=1)
    got = _compare(c, warm)
    one, two = got[1], got[2]
    out: dict[str, Any] = {
        "what": f"{n} paper flights{' (10 s)' if quick else ''} twice on the Dask engine, 1 vs 2 local workers",
        "flights_per_s_1": one["flights_per_s"],
        "flights_per_s_2": two["flights_per_s"],
        "scaling": two["flights_per_s"] / one["flights_per_s"],
        "overhead_frac": one["overhead_frac"],
        "one_worker": one,
        "two_workers": two,
    }
    if not quick:
        out["paper_1000_wall_s"] = _thousand(warm)
    return out


def summary_lines(res: dict) -> list[str]:
    lines = [
        f"campaign: {res['what']}",
        f"  1 worker : {res['flights_per_s_1']:.2f} flights/s",
        f"  2 workers: {res['flights_per_s_2']:.2f} flights/s  (scaling {res['scaling']:.2f}x)",
        f"  engine overhead per flight: {100 * res['overhead_frac']:.1f} % of the flight's own wall time",
    ]
    if "paper_1000_wall_s" in res:
        lines.append(f"  1,000 paper flights on 2 workers: {res['paper_1000_wall_s']:.0f} s")
    return lines
