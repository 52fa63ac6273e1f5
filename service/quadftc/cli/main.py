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


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="quadftc", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    for name, module, help_text in SUBCOMMANDS:
        command = sub.add_parser(name, help=help_text)
        module.configure(command)
        command.set_defaults(func=module.main)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
