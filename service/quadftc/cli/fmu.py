"""`quadftc fmu build`: build the built-in quadrotor FMU."""

from __future__ import annotations

import argparse


def configure(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="fmu_cmd", required=True)
    build = sub.add_parser("build", help="build the FMU from its C sources with the system C compiler")
    build.add_argument("--out", default=None, help="where to write the .fmu (default: the user cache)")
    build.add_argument("--force", action="store_true", help="rebuild even if a cached build matches")


def main(args: argparse.Namespace) -> int:
    from quadftc.plant.build import build_fmu

    path = build_fmu(out=args.out, force=args.force)
    print(path)  # contract: the built FMU's path is the last line
    return 0
