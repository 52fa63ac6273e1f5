"""The `quadftc` command line. Each subcommand imports its module lazily so that `quadftc --help`
stays instant and a missing optional part only breaks its own subcommand."""

from __future__ import annotations

import argparse
import sys


def _fmu_build(args: argparse.Namespace) -> int:
    from quadftc.plant.build import build_fmu

    path = build_fmu(out=args.out, force=args.force)
    print(path)  # contract: the built FMU's path is the last line
    return 0


def _run(args: argparse.Namespace) -> int:
    from quadftc.cli.run import main as run_main

    return run_main(args)


def _bench(args: argparse.Namespace) -> int:
    from quadftc.cli.bench import main as bench_main

    return bench_main(args)


def _plant(args: argparse.Namespace) -> int:
    from quadftc.cli.plant import main as plant_main

    return plant_main(args)


def _router(args: argparse.Namespace) -> int:
    from quadftc.cli.router import main as router_main

    return router_main(args)


def _reproduce(args: argparse.Namespace) -> int:
    from quadftc.cli.reproduce import main as reproduce_main

    return reproduce_main(args)


def _service_settings(args: argparse.Namespace):
    import os

    if args.config:
        os.environ["QUADFTC_CONFIG"] = args.config  # read by the settings' file source
    from quadftc.api.settings import Settings

    given = {"host": args.host, "port": args.port, "data_dir": args.data, "viser_port": args.viser_port}
    settings = Settings(**{k: v for k, v in given.items() if v is not None})
    return settings.model_copy(update={"viser_port": None}) if args.no_view else settings


def _serve(args: argparse.Namespace) -> int:
    from quadftc.api.server import serve

    return serve(_service_settings(args))


def _demo(args: argparse.Namespace) -> int:
    from quadftc.api.server import serve

    return serve(_service_settings(args), demo=True)


def _service_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--host", default=None, help="address to bind (default 127.0.0.1, $QUADFTC_HOST)")
    p.add_argument("--port", type=int, default=None, help="HTTP port (default 8000; 0: any free port)")
    p.add_argument("--data", default=None, help="data directory (default $QUADFTC_DATA or ~/.local/share/quadftc)")
    p.add_argument("--viser-port", type=int, default=None, help="port of the 3D view (default 8080; 0: any free port)")
    p.add_argument("--no-view", action="store_true", help="serve without the 3D view")
    p.add_argument(
        "--config",
        default=None,
        help="TOML settings file (default $QUADFTC_CONFIG or "
        "~/.config/quadftc/settings.toml); the token goes there or in "
        "$QUADFTC_TOKEN",
    )


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="quadftc", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)

    fmu = sub.add_parser("fmu", help="the built-in quadrotor FMU").add_subparsers(dest="fmu_cmd", required=True)
    build = fmu.add_parser("build", help="build the FMU from its C sources with the system C compiler")
    build.add_argument("--out", default=None, help="where to write the .fmu (default: the user cache)")
    build.add_argument("--force", action="store_true", help="rebuild even if a cached build matches")
    build.set_defaults(func=_fmu_build)

    run = sub.add_parser("run", help="fly a scenario and print its metrics as JSON")
    run.add_argument("--scenario", default="paper-fault", help="preset name (see --list)")
    run.add_argument("--list", action="store_true", help="list the scenario presets and exit")
    run.add_argument("--no-adapt", action="store_true", help="adaptation off (the paper's comparison)")
    run.add_argument("--json", default=None, help="write the metrics JSON to this file")
    run.add_argument("--telemetry", default=None, help="write every inner-step sample to this CSV")
    run.add_argument("--transport", choices=["inproc", "zenoh"], default="inproc")
    run.add_argument("--solver", choices=["fast", "ipopt"], default=None, help="MPC solver")
    run.add_argument("--duration", type=float, default=None, help="override the scenario's duration [s]")
    run.add_argument("--fmu", default=None, help="fly another FMU instead of the built-in one")
    run.add_argument("--mapping", default=None, help="variable mapping (TOML/JSON) for --fmu")
    run.add_argument("--connect", action="append", default=[], help="zenoh endpoint(s) to connect to")
    run.add_argument("--listen", action="append", default=[], help="zenoh endpoint(s) to listen on")
    run.add_argument("--plant", default="quadrotor", help="name of the remote plant node (with --connect)")
    run.add_argument(
        "--no-pin",
        action="store_true",
        help="zenoh: do not pin the lock-step run to one CPU (pinning saves cross-CPU wake-ups)",
    )
    run.set_defaults(func=_run)

    bench = sub.add_parser("bench", help="benchmarks (median, p99 and ratios against a baseline)")
    bench.add_argument("what", nargs="?", default="all", choices=["all", "mpc", "plant", "cosim", "http"])
    bench.add_argument("--json", default=None, help="write the results JSON to this file")
    bench.add_argument("--quick", action="store_true", help="fewer samples (smoke test)")
    bench.set_defaults(func=_bench)

    plant = sub.add_parser("plant", help="host one FMU as a Zenoh plant node")
    plant.add_argument("--fmu", default=None, help="FMU path (default: the built-in quadrotor)")
    plant.add_argument("--mapping", default=None)
    plant.add_argument("--name", default="quadrotor")
    plant.add_argument("--connect", action="append", default=[])
    plant.add_argument("--listen", action="append", default=[])
    plant.add_argument("--chaos-drop", type=float, default=0.0, help="drop each command with this probability")
    plant.add_argument("--chaos-delay-ms", type=float, default=0.0, help="deliver the other commands this late")
    plant.add_argument("--chaos-seed", type=int, default=0, help="seed of the chaos RNG")
    plant.set_defaults(func=_plant)

    router = sub.add_parser("router", help="a Zenoh router for distributed set-ups")
    router.add_argument("--listen", action="append", default=[])
    router.set_defaults(func=_router)

    rep = sub.add_parser("reproduce", help="every Section 6 study of the paper: PNG figures, report.md, metrics.json")
    rep.add_argument("--out", default="out/reproduce", help="output folder (default out/reproduce)")
    rep.add_argument("--quick", action="store_true", help="a small version: coarse sweep, fewer initial positions")
    rep.add_argument("--jobs", type=int, default=None, help="worker processes (default: the usable cores)")
    rep.add_argument(
        "--transport",
        choices=["inproc", "zenoh"],
        default="zenoh",
        help="zenoh lock-step (default; falls back to inproc, with a note, when unavailable)",
    )
    rep.add_argument("--fmu", default=None, help="the quadrotor FMU to fly (default: the built-in one)")
    rep.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    rep.add_argument(
        "--publish",
        default=None,
        metavar="REPO",
        help="also write the README figures (REPO/web/figures) and README section",
    )
    rep.set_defaults(func=_reproduce)

    serve = sub.add_parser("serve", help="the co-simulation service: HTTP API (/docs), dashboard, 3D view")
    _service_options(serve)
    serve.set_defaults(func=_serve)

    demo = sub.add_parser("demo", help="serve, and fly the paper's fault scenario in real time")
    _service_options(demo)
    demo.set_defaults(func=_demo)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
