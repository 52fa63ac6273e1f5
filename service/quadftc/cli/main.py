"""The `quadftc` command line: fly scenarios, serve the service, run benchmarks, reproduce the paper.

Every subcommand is a module of quadftc.cli with `configure(parser)` (its arguments) and
`main(args) -> int`; this module only registers them. The modules import what they fly inside
main(), so `quadftc --help` stays instant and a broken part breaks only its own subcommand.
"""

from __future__ import annotations

import argparse
import sys

from quadftc.cli import bench, campaign, credentials, demo, export, fmu, plant, reproduce, router, run, serve

SUBCOMMANDS = (  # (name, module, help), in the order `quadftc --help` lists them
    ("fmu", fmu, "the built-in quadrotor FMU"),
    ("run", run, "fly a scenario and print its metrics as JSON"),
    ("export", export, "one stored run as MCAP (Foxglove), CSV or JSON"),
    ("bench", bench, "benchmarks (median, p99 and ratios against a baseline)"),
    ("plant", plant, "host one FMU as a Zenoh plant node"),
    ("router", router, "a Zenoh router for distributed set-ups"),
    ("credentials", credentials, "bus credentials and TLS certificates for plants on other machines"),
    ("campaign", campaign, "a fault campaign (TOML/JSON) on Dask: results table, tolerance maps, summary"),
    ("reproduce", reproduce, "every Section 6 study of the paper: PNG figures, report.md, metrics.json"),
    ("serve", serve, "the co-simulation service: HTTP API (/docs), dashboard, 3D view"),
    ("demo", demo, "serve, and fly the paper's fault scenario in real time"),
)


DESCRIPTION = """\
quadftc co-simulates a quadrotor plant (an FMI co-simulation FMU) with the dual-rate adaptive
fault-tolerant MPC of Xu, Suleman & Shi (Automatica 153, 2023): fly a scenario with faults and
read how the controller coped, serve the same as an HTTP API with a dashboard and a 3D view, host
plants on other machines over Zenoh, and reproduce the paper's Section 6 studies."""

EPILOG = (
    "Start with: quadftc run --list, quadftc run --scenario paper-fault, or quadftc serve. "
    "Help on one command: quadftc COMMAND --help."
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="quadftc",
        description=DESCRIPTION,
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = parser.add_subparsers(dest="command", required=True)
    for name, module, help_text in SUBCOMMANDS:
        command = sub.add_parser(name, help=help_text)
        module.configure(command)
        command.set_defaults(func=module.main)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except Exception as exc:
        line = user_error(exc)
        if line is None:  # a bug, not the user's input: the traceback is what helps
            raise
        print(f"quadftc {args.command}: error: {line}", file=sys.stderr)
        return 2


def user_error(exc: Exception) -> str | None:
    """One line (the problem, then a hint) for an error in what the user gave; None for a bug."""
    # imported here: `quadftc --help` must not load numpy or sqlite
    from pydantic import ValidationError

    from quadftc.plant.interface import FMICallError, MappingError, PlantError
    from quadftc.store.sqlite import InUse

    if isinstance(exc, InUse):
        return f"{exc} (stop it, or give this one another --data directory)"
    if isinstance(exc, MappingError):
        return f"{exc} (the mapping file's format: README, 'Another FMU, another host')"
    if isinstance(exc, FMICallError):
        return f"the FMU failed: {exc} (its own messages are in the log above)"
    if isinstance(exc, PlantError):
        return f"{exc} (--fmu takes an FMI 2.0 or 3.0 co-simulation .fmu file)"
    if isinstance(exc, ValidationError):
        problems = "; ".join(f"{'.'.join(map(str, e['loc'])) or 'input'}: {e['msg']}" for e in exc.errors())
        return f"invalid input: {problems}"
    if isinstance(exc, OSError) and exc.filename is not None:
        return f"{exc.strerror or exc}: {exc.filename} (check the path)"
    return None


if __name__ == "__main__":
    sys.exit(main())
