"""The whole reproduction: fly the studies in parallel, draw the figures, write the report."""

from __future__ import annotations

import datetime as _dt
import platform
import time
from pathlib import Path
from typing import Any

from quadftc.control.config import ControllerConfig
from quadftc.reproduce import FIGURE_FORMATS
from quadftc.reproduce import envelope as env
from quadftc.reproduce.recovery import recovery_runs
from quadftc.reproduce.runner import Pool, default_jobs, resolve_transport
from quadftc.reproduce.studies import FAR_STARTS_FULL, FAR_STARTS_QUICK, figure_runs

FULL_BISECTION_ROUNDS = 3  # edge resolution = grid step / 8
QUICK_BISECTION_ROUNDS = 1

# Figure files of the report (and, small, of the README under web/figures/).
FIGURES = {
    "fig5": "fig5_translation.png",
    "fig6": "fig6_rotation.png",
    "fig7": "fig7_estimates.png",
    "fig8": "fig8_inputs.png",
    "fig9": "fig9_convergence.png",
    "fig10": "fig10_gust.png",
    "fig11": "fig11_mass.png",
    "envelope": "envelope.png",
    "c2": "fig3_c2.png",
    "c1": "fig4_c1.png",
    "controllers": "controllers_paper_fault.png",
    "identifiability": "identifiability.png",
    "sensitivity": "sensitivity.png",
}
README_FIGURES = ("fig5", "fig7", "envelope", "c2")  # always PNG: the README shows them inline
REPORT_DPI, README_DPI = 100, 80


def figure_files(fmt: str = "png") -> dict[str, str]:
    """Each figure's file name in format `fmt` (FIGURES holds the PNG names)."""
    return {key: str(Path(name).with_suffix(f".{fmt}")) for key, name in FIGURES.items()}


def fly_studies(pool: Pool, quick: bool, tolerance: env.Tolerance) -> tuple[dict, list[env.Sweep], int]:
    """Figure runs and the sweep grid in one batch (the most parallel work), then the bisection
    rounds; returns (outcomes by name, the sweeps with their judged points, bisection rounds flown)."""
    sweeps = env.make_sweeps(quick)
    grid = [r for s in sweeps for r in env.sweep_runs(s, s.grid)]
    outcomes = pool.run(figure_runs(quick) + recovery_runs(quick) + grid, "figure runs + sweep grid")
    for s in sweeps:
        env.record(s, s.grid, outcomes, tolerance)
    rounds = QUICK_BISECTION_ROUNDS if quick else FULL_BISECTION_ROUNDS
    flown = 0
    for k in range(rounds):
        todo = {s.key: s.refinements() for s in sweeps}
        runs = [r for s in sweeps for r in env.sweep_runs(s, todo[s.key])]
        if not runs:
            break
        got = pool.run(runs, f"bisection {k + 1}/{rounds}")
        outcomes.update(got)
        for s in sweeps:
            env.record(s, todo[s.key], got, tolerance)
        flown += 1
    return outcomes, sweeps, flown


def draw(
    outcomes: dict,
    sweeps: list[env.Sweep],
    bounds: dict,
    tolerance: env.Tolerance,
    far_starts,
    targets: list[tuple[Path, int, tuple[str, ...], bool, str]],
    cfg: ControllerConfig,
) -> None:
    """Draw each figure once, made ready for print, and save it to every (folder, dpi, keys,
    palette, format) target that wants it."""
    from quadftc.reproduce import figures as F

    makers = _figure_makers(outcomes, sweeps, bounds, tolerance, far_starts, cfg)
    for key, make in makers.items():
        wanted = [(folder, dpi, palette, fmt) for folder, dpi, keys, palette, fmt in targets if key in keys]
        if not wanted:
            continue
        fig = F.print_ready(make())
        for folder, dpi, palette, fmt in wanted:
            F.save(fig, folder / figure_files(fmt)[key], dpi, palette)
        F.close(fig)


def _figure_makers(
    outcomes: dict, sweeps: list[env.Sweep], bounds: dict, tolerance: env.Tolerance, far_starts, cfg: ControllerConfig
) -> dict:
    """Each figure's key and how to draw it (the stability plots need no flights)."""
    from quadftc.reproduce import figures as F
    from quadftc.reproduce import recovery_figures as RF
    from quadftc.reproduce.recovery_report import sensitivity_doc
    from quadftc.reproduce.stability_plots import plot_c1, plot_c2
    from quadftc.sim.presets import preset
    from quadftc.sim.scenario import Gust

    tels = {n: o.telemetry for n, o in outcomes.items() if o.telemetry is not None}
    sens_rows = sensitivity_doc(outcomes)
    gust = preset("gust").faults[0]
    if not isinstance(gust, Gust) or gust.at_s is None:
        raise ValueError(f"the gust preset must start with a timed gust, not {gust!r}")
    return {
        "fig5": lambda: F.fig5_translation(tels),
        "fig6": lambda: F.fig6_rotation(tels),
        "fig7": lambda: F.fig7_estimates(tels),
        "fig8": lambda: F.fig8_inputs(tels, cfg),
        "fig9": lambda: F.fig9_convergence(tels, far_starts),
        "fig10": lambda: F.fig10_gust(tels, gust.at_s, gust.duration_s),
        "fig11": lambda: F.fig11_mass(tels),
        "envelope": lambda: F.fig_envelope(sweeps, bounds, (tolerance.peak_m, tolerance.last5_m)),
        "c2": lambda: plot_c2(cfg),
        "c1": lambda: plot_c1(cfg),
        "controllers": lambda: RF.fig_controllers(tels),
        "identifiability": lambda: RF.fig_identifiability(tels),
        "sensitivity": lambda: RF.fig_sensitivity(sens_rows),
    }


def reproduce(
    out: str | Path,
    quick: bool = False,
    jobs: int | None = None,
    transport: str = "zenoh",
    fmu_path: str | None = None,
    progress: bool = True,
    publish: str | Path | None = None,
    tolerance: env.Tolerance | None = None,
    command: str | None = None,
    scheduler: str | None = None,
    figure_format: str = "png",
) -> dict:
    """Fly every Section 6 study and write figures (in `figure_format`), report.md and metrics.json
    into `out`. With `publish` (a checkout's root): also the small README figures (PNG) under
    web/figures/ and the README section between its markers. The flights fly on the Dask engine: an
    embedded local cluster of `jobs` workers, or the workers of a running `scheduler`. Returns the
    metrics document."""
    if figure_format not in FIGURE_FORMATS:
        raise ValueError(f"figure format {figure_format!r}: one of {', '.join(FIGURE_FORMATS)}")
    t0 = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    tolerance = tolerance or env.Tolerance()
    cfg = ControllerConfig.paper()
    jobs = jobs or default_jobs()
    tr = resolve_transport(transport)
    if fmu_path is None:  # build the FMU once, before the workers start
        from quadftc.plant.build import default_fmu

        fmu_path = str(default_fmu())
    with Pool(jobs, tr, fmu_path, progress, scheduler) as pool:
        outcomes, sweeps, rounds = fly_studies(pool, quick, tolerance)
        n_runs, engine = pool.flown, pool.describe()
    t_flights = time.perf_counter() - t0

    bounds = {s.key: env.bounds_for(s, cfg) for s in sweeps}
    far_starts = FAR_STARTS_QUICK if quick else FAR_STARTS_FULL
    draw(outcomes, sweeps, bounds, tolerance, far_starts, _figure_targets(out, publish, figure_format), cfg)

    meta = {**_meta(command, quick, jobs, n_runs, t_flights, fmu_path), "engine": engine}
    doc = metrics_doc(meta, tr, tolerance, outcomes, sweeps, bounds, rounds, cfg, figure_format)
    doc["meta"]["wall_s"] = time.perf_counter() - t0  # the report's own writing is milliseconds
    write_outputs(out, publish, doc, outcomes, sweeps, bounds, tolerance, far_starts, cfg)
    return doc


def _meta(command: str | None, quick: bool, jobs: int, n_runs: int, t_flights: float, fmu_path: str) -> dict:
    """How and when the runs were made (the total wall time is added once the figures are drawn)."""
    return {
        "command": command or f"quadftc reproduce{' --quick' if quick else ''}",
        "quick": quick,
        "jobs": jobs,
        "n_runs": n_runs,
        "flights_wall_s": t_flights,
        "generated_utc": _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "python": platform.python_version(),
        "fmu": str(fmu_path),
    }


def _figure_targets(
    out: Path, publish: str | Path | None, fmt: str = "png"
) -> list[tuple[Path, int, tuple[str, ...], bool, str]]:
    """Every figure into `out` in `fmt`; with `publish`, the README's few, smaller PNGs under web/figures/."""
    targets = [(out, REPORT_DPI, tuple(FIGURES), False, fmt)]
    if publish is not None:
        targets.append((Path(publish) / "web" / "figures", README_DPI, README_FIGURES, True, "png"))
    return targets


def hover_loe_bound(cfg: ControllerConfig) -> float:
    """The largest loss of effectiveness at which a level hover is possible with T-bar = 2 N."""
    # the fault-free anchor hovers, so the interval exists
    hover_loe = env.hover_interval("loe", False, 2.0, cfg.bounds.tau_bar, env.HOVER_SEARCH["loe"], cfg)
    if hover_loe is None:
        raise RuntimeError("the fault-free quadrotor cannot hover at T-bar = 2 N")
    return hover_loe[1]


def metrics_doc(
    meta: dict,
    tr,
    tolerance: env.Tolerance,
    outcomes: dict,
    sweeps: list[env.Sweep],
    bounds: dict,
    rounds: int,
    cfg,
    figure_format: str = "png",
) -> dict[str, Any]:
    """metrics.json: how the runs were made, the analyses, and every run's spec and results."""
    from quadftc.reproduce import report as R
    from quadftc.reproduce.recovery_report import recovery_doc
    from quadftc.reproduce.stability_plots import stability_numbers

    return {
        "meta": meta,
        # "requested" is always "name" now; the key stays because metrics.json's readers expect it
        "transport": {"name": tr.name, "requested": tr.name, "note": tr.note},
        "tolerance": {
            "peak_m": tolerance.peak_m,
            "last5_m": tolerance.last5_m,
            "fallback_frac": tolerance.fallback_frac,
            "text": tolerance.describe(),
        },
        "stability": stability_numbers(cfg),
        "recovery": recovery_doc(outcomes, meta["quick"], tolerance),
        "hover_loe_bound_T2": hover_loe_bound(cfg),
        "envelope_meta": {"bisection_rounds": rounds, "fault_time_s": 15.0},
        "envelope": {s.key: R.sweep_doc(s, bounds[s.key]) for s in sweeps},
        "claims": R.claims(sweeps, bounds, cfg),
        "figures": figure_files(figure_format),
        "runs": {n: _run_doc(o) for n, o in outcomes.items()},
    }


def _run_doc(o) -> dict:
    return {
        "spec": o.spec,
        "status": o.status,
        "error": o.error,
        "metrics": o.metrics,
        "extra": o.extra,
        "wall_s": o.wall_s,
    }


def write_outputs(
    out: Path,
    publish: str | Path | None,
    doc: dict,
    outcomes: dict,
    sweeps: list[env.Sweep],
    bounds: dict,
    tolerance: env.Tolerance,
    far_starts,
    cfg: ControllerConfig,
) -> None:
    """report.md and metrics.json into `out`; with `publish`, the README section too."""
    from quadftc.reproduce import report as R

    report = R.report_md(doc, outcomes, sweeps, bounds, tolerance, doc["figures"], far_starts, cfg)
    (out / "report.md").write_text(report)
    R.write_json(out / "metrics.json", doc)
    if publish is not None:
        figs = {k: f"web/figures/{FIGURES[k]}" for k in README_FIGURES}
        R.update_readme(Path(publish) / "README.md", R.readme_section(doc, sweeps, bounds, tolerance, figs, cfg))
