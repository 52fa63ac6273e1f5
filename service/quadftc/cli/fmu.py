"""`quadftc fmu build [--fmi 2|3]`: build the built-in quadrotor FMU (FMI 2.0 or 3.0 Co-Simulation);
`quadftc fmu build-controller`: build the paper's controller as an FMI 2.0 Co-Simulation FMU."""

from __future__ import annotations

import argparse

from quadftc.control.config import PROFILES


def configure(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="fmu_cmd", required=True)
    build = sub.add_parser("build", help="build the FMU from its C sources with the system C compiler")
    build.add_argument("--out", default=None, help="where to write the .fmu (default: the user cache)")
    build.add_argument("--force", action="store_true", help="rebuild even if a cached build matches")
    build.add_argument(
        "--fmi", type=int, choices=[2, 3], default=2, help="FMI version: 2 (default) or 3, from the same model.c"
    )

    ctrl = sub.add_parser(
        "build-controller",
        help="build the paper's controller as an FMI 2.0 Co-Simulation FMU (C generated from its CasADi functions)",
    )
    ctrl.add_argument("--out", default=None, help="where to write the .fmu (default: the user cache)")
    ctrl.add_argument("--force", action="store_true", help="rebuild even if a cached build matches")
    ctrl.add_argument(
        "--profile",
        choices=list(PROFILES),
        default="paper",
        help="the controller configuration built into the FMU (default: paper, Section 6)",
    )


def main(args: argparse.Namespace) -> int:
    if args.fmu_cmd == "build-controller":
        from quadftc.control.config import ControllerConfig
        from quadftc.plant.controller_build import build_controller_fmu

        path = build_controller_fmu(ControllerConfig.profile(args.profile), out=args.out, force=args.force)
    else:
        from quadftc.plant.build import build_fmu

        path = build_fmu(out=args.out, force=args.force, fmi=args.fmi)
    print(path)  # contract: the built FMU's path is the last line
    return 0
