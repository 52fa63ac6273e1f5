"""Co-simulation benchmark: lock-step speed over Zenoh with the plant node in its own
process, real-time jitter and missed deadlines, and the Zenoh round trip.

    quadftc bench cosim [--json FILE] [--quick]

The baseline is the in-process driver flying the same scenario in the same process, so every
figure is also given as a ratio against it (the machine's load moves both alike).
"""

from __future__ import annotations

import statistics
import time
from typing import TYPE_CHECKING

from quadftc.bench.stalls import sleep_loop_stalls
from quadftc.sim.core import RunStatus
from quadftc.sim.presets import preset

if TYPE_CHECKING:
    from quadftc.bus.ctrl_node import RunOutcome
    from quadftc.engine.zenoh import ZenohRun


def _wall(fn, repeats: int) -> list[float]:
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = fn()
        out.append(time.perf_counter() - t0)
        if result.status is not RunStatus.finished:
            raise RuntimeError(f"benchmark run did not finish: {result.status.value} {result.error}")
    return out


def _outcome(run: ZenohRun) -> RunOutcome:
    """The controller's outcome of a finished run (which always has one)."""
    from quadftc.bus.ctrl_node import RunOutcome

    outcome = run.outcome
    if not isinstance(outcome, RunOutcome):
        raise RuntimeError(f"the run ended without an outcome: {outcome!r}")
    return outcome


def _zenoh_flight(spec, fmu, options) -> tuple[float, float]:
    """(wall time of the whole run [s], of the flight alone: the controller's mean step period
    times the steps, i.e. without spawning the plant process and loading the FMU [s])."""
    from quadftc.engine.zenoh import ZenohRun

    t0 = time.perf_counter()
    run = ZenohRun(spec, fmu_path=fmu, options=options)
    result = run.run()
    wall = time.perf_counter() - t0
    if result.status is not RunStatus.finished:
        raise RuntimeError(f"benchmark run did not finish: {result.status.value} {result.error}")
    return wall, _outcome(run).stats["period"]["mean_us"] * run.n_steps / 1e6


def lockstep(repeats: int = 3) -> dict:
    """The 30 s paper scenario: in-process (the baseline) and over Zenoh with the plant node in its
    own process, the outer loop a participant of its own or inline, pinned to one CPU or not."""
    from quadftc.bus.affinity import default_cpu
    from quadftc.engine.inprocess import fly
    from quadftc.engine.zenoh import ZenohOptions
    from quadftc.plant.build import default_fmu

    spec, fmu = preset("paper-fault"), default_fmu()
    fly(spec, fmu_path=fmu)  # warm: compiled MPC, built FMU
    inproc = statistics.median(_wall(lambda: fly(spec, fmu_path=fmu), repeats))
    sim_s = spec.duration_s
    variants = {
        "inline_pinned": ZenohOptions(pin_cpu=default_cpu()),  # what `quadftc run --transport zenoh` does
        "inline_unpinned": ZenohOptions(),
        "split_pinned": ZenohOptions(pin_cpu=default_cpu(), outer_participant=True),
    }
    out: dict[str, object] = {
        "scenario": spec.name,
        "sim_s": sim_s,
        "inproc_wall_s_median": inproc,
        "inproc_speed_factor": sim_s / inproc,
    }
    flight_speed: dict[str, float] = {}
    for name, options in variants.items():
        runs = [_zenoh_flight(spec, fmu, options) for _ in range(repeats)]
        wall, flight = statistics.median(r[0] for r in runs), statistics.median(r[1] for r in runs)
        flight_speed[name] = sim_s / flight
        out[name] = {
            "wall_s_median": wall,
            "flight_s_median": flight,
            "speed_factor_total": sim_s / wall,
            "speed_factor_flight": flight_speed[name],
            "flight_over_inproc_ratio": flight / inproc,
        }
    out["lockstep_speed_factor"] = flight_speed["inline_pinned"]
    out["note"] = (
        "speed_factor_flight: sim time over the flight's wall time (the controller's mean step period x "
        "steps); speed_factor_total also counts spawning the plant process and loading the FMU"
    )
    return out


def realtime(duration_s: float = 60.0, speed: float = 1.0) -> dict:
    from quadftc.engine.zenoh import ZenohOptions, ZenohRun
    from quadftc.plant.build import default_fmu

    # the spiral ends at rest at 30 s; longer flights hover there
    spec = preset("paper-nominal").with_overrides(duration_s=duration_s)
    run = ZenohRun(spec, fmu_path=default_fmu(), options=ZenohOptions(realtime=True, speed=speed))
    t0 = time.perf_counter()
    result = run.run()
    wall = time.perf_counter() - t0
    if result.status is not RunStatus.finished:
        raise RuntimeError(f"real-time run did not finish: {result.error}")
    outcome = _outcome(run)
    plant = dict(outcome.plant_status.stats) if outcome.plant_status else {}
    jitter = dict(plant.get("jitter", {}))
    period = dict(outcome.stats.get("period", {}))
    return {
        "sim_s": duration_s,
        "speed": speed,
        "wall_s": wall,
        "realtime_jitter_median_ms": jitter.get("median_us", float("nan")) / 1e3,
        "realtime_jitter_p99_ms": jitter.get("p99_us", float("nan")) / 1e3,
        "realtime_jitter_max_ms": jitter.get("max_us", float("nan")) / 1e3,
        "missed_deadlines": int(plant.get("held_steps", -1)),
        "late_arrivals": int(plant.get("late_arrivals", -1)),
        "controller_period_p99_ms": period.get("p99_us", float("nan")) / 1e3,
        "steps": int(plant.get("steps", 0)),
    }


def rtt(n: int = 2000) -> dict:
    from quadftc.bus.session import measure_rtt_us, summarize_us

    s = summarize_us(measure_rtt_us(n))
    return {"zenoh_rtt_median_us": s["median_us"], "zenoh_rtt_p99_us": s["p99_us"], "samples": s["n"]}


def run(quick: bool = False) -> dict:
    lock = lockstep(repeats=1 if quick else 3)
    baseline = sleep_loop_stalls(5.0 if quick else 60.0)
    rt = realtime(duration_s=5.0 if quick else 60.0)
    trip = rtt(300 if quick else 2000)
    return {
        "lockstep_speed_factor": lock["lockstep_speed_factor"],
        "realtime_jitter_p99_ms": rt["realtime_jitter_p99_ms"],
        "missed_deadlines": rt["missed_deadlines"],
        "zenoh_rtt_median_us": trip["zenoh_rtt_median_us"],
        "lockstep": lock,
        "realtime": rt,
        "machine_sleep_loop": baseline,
        "rtt": trip,
    }


if __name__ == "__main__":
    import json
    import sys

    print(json.dumps(run(quick="--quick" in sys.argv), indent=2))
