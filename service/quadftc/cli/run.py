"""`quadftc run`: fly a scenario and print its metrics as JSON."""

from __future__ import annotations

import argparse
import json
import sys

from quadftc.sim.presets import PRESETS, preset
from quadftc.sim.scenario import ScenarioSpec


def resolve_spec(args: argparse.Namespace) -> ScenarioSpec:
    """The preset with the command-line overrides, re-validated (a shorter duration may cut a fault)."""
    data = preset(args.scenario).model_dump()
    if args.no_adapt:
        data["controller"]["adapt"] = False
    if args.solver:
        data["controller"]["solver"] = args.solver
    if args.duration is not None:
        data["duration_s"] = args.duration
    return ScenarioSpec.model_validate(data)


def main(args: argparse.Namespace) -> int:
    if args.list:
        for name, spec in PRESETS.items():
            print(f"{name:22s} {spec.description}")
        return 0
    try:
        spec = resolve_spec(args)
    except (KeyError, ValueError) as exc:
        print(f"quadftc run: {exc}", file=sys.stderr)
        return 2
    if args.transport == "zenoh":
        from quadftc.bus.affinity import default_cpu
        from quadftc.engine.zenoh import fly_zenoh

        result = fly_zenoh(
            spec,
            fmu_path=args.fmu,
            mapping=args.mapping,
            connect=args.connect,
            listen=args.listen,
            plant=args.plant,
            pin_cpu=None if args.no_pin else default_cpu(),
        )
    else:
        from quadftc.engine.inprocess import fly

        result = fly(spec, fmu_path=args.fmu, mapping=args.mapping)
    out = {
        "scenario": spec.name,
        "status": result.status.value,
        "error": result.error,
        "wall_s": round(result.wall_s, 3),
        **result.metrics,
    }
    text = json.dumps(out, indent=2)
    print(text)
    if args.json:
        with open(args.json, "w") as fh:
            fh.write(text + "\n")
    if args.telemetry:
        result.telemetry.to_csv(args.telemetry)
    return 0 if result.status.value == "finished" else 1
