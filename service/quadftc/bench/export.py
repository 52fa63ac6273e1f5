"""Export benchmark: a 30 s paper-fault run written as MCAP, against the CSV export of the same
rows as the baseline (both through quadftc.export.write_run, alternated, in one process).

    quadftc bench export [--json FILE] [--quick]

Wall and CPU time per export [s], median and p99, and the MCAP/CSV ratios; the bound the export
is held to is a 30 s run in under a second.
"""

from __future__ import annotations

import io
import time

import numpy as np

from quadftc.export import Format, RunLog, write_run

TARGET_S = 1.0


def _once(log: RunLog, fmt: Format) -> tuple[float, float, int]:
    out = io.BytesIO()
    wall, cpu = time.perf_counter(), time.process_time()
    write_run(log, fmt, out)
    return time.perf_counter() - wall, time.process_time() - cpu, len(out.getvalue())


def _stats(values: list[float]) -> dict[str, float]:
    a = np.asarray(values)
    return {"median_s": float(np.median(a)), "p99_s": float(np.percentile(a, 99))}


def run(quick: bool = False) -> dict:
    from quadftc.engine.inprocess import fly
    from quadftc.plant.build import default_fmu
    from quadftc.sim.presets import preset

    result = fly(preset("paper-fault"), fmu_path=default_fmu())
    log = RunLog(
        run_id="bench", rows=result.telemetry.data, events=result.events, name=result.spec.name, metrics=result.metrics
    )
    repeats = 3 if quick else 15
    samples: dict[str, dict[str, list[float]]] = {f: {"wall": [], "cpu": []} for f in ("mcap", "csv")}
    size = {}
    formats: tuple[Format, ...] = ("mcap", "csv")
    for _ in range(repeats):
        for fmt in formats:
            wall, cpu, size[fmt] = _once(log, fmt)
            samples[fmt]["wall"].append(wall)
            samples[fmt]["cpu"].append(cpu)
    out: dict[str, object] = {"what": "export of the 30 s paper-fault run", "rows": int(result.telemetry.n)}
    for fmt in ("mcap", "csv"):
        out[fmt] = {"wall": _stats(samples[fmt]["wall"]), "cpu": _stats(samples[fmt]["cpu"]), "bytes": size[fmt]}
    for clock in ("wall", "cpu"):
        mcap, csv = out["mcap"][clock], out["csv"][clock]  # type: ignore[index]
        out[f"ratio_{clock}_median"] = mcap["median_s"] / csv["median_s"]
        out[f"ratio_{clock}_p99"] = mcap["p99_s"] / csv["p99_s"]
    out["target_s"] = TARGET_S
    # wall time carries the machine's load; CPU time is what the export itself costs
    out["meets_target_wall"] = out["mcap"]["wall"]["median_s"] < TARGET_S  # type: ignore[index]
    out["meets_target_cpu"] = out["mcap"]["cpu"]["median_s"] < TARGET_S  # type: ignore[index]
    return out


def summary_lines(res: dict) -> list[str]:
    lines = [f"export: {res['what']} ({res['rows']} rows)"]
    for fmt in ("mcap", "csv"):
        r = res[fmt]
        lines.append(
            f"  {fmt:4s} wall median {r['wall']['median_s'] * 1e3:.0f} ms p99 {r['wall']['p99_s'] * 1e3:.0f} ms, "
            f"cpu median {r['cpu']['median_s'] * 1e3:.0f} ms, {r['bytes'] / 1e6:.2f} MB"
        )
    lines.append(
        f"  mcap/csv: wall median x{res['ratio_wall_median']:.2f} p99 x{res['ratio_wall_p99']:.2f}, "
        f"cpu median x{res['ratio_cpu_median']:.2f}; under {res['target_s']:g} s: wall {res['meets_target_wall']}, "
        f"cpu {res['meets_target_cpu']}"
    )
    return lines
