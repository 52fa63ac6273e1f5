"""`quadftc serve`: the co-simulation service (HTTP API, dashboard, 3D view)."""

from __future__ import annotations

import argparse


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--host", default=None, help="address to bind (default 127.0.0.1, $QUADFTC_HOST)")
    parser.add_argument("--port", type=int, default=None, help="HTTP port (default 8000; 0: any free port)")
    parser.add_argument("--data", default=None, help="data directory (default $QUADFTC_DATA or ~/.local/share/quadftc)")
    parser.add_argument(
        "--viser-port",
        type=int,
        default=None,
        help="loopback port of the 3D view's own server (default 0: any free one); browsers open the view "
        "at /view/ on the service's port",
    )
    parser.add_argument("--no-view", action="store_true", help="serve without the 3D view")
    parser.add_argument(
        "--max-live-runs",
        type=_live_runs,
        default=None,
        metavar="N",
        help="runs flying at once, 1 to 256 (default 20, $QUADFTC_MAX_LIVE_RUNS); a new run beyond it is "
        "refused with 409 until one ends",
    )
    parser.add_argument(
        "--zenoh-listen",
        action="append",
        default=None,
        metavar="ENDPOINT",
        help="where plant nodes connect (repeatable; default tcp/127.0.0.1:0, a free port printed at start-up; "
        "beyond loopback only tls/HOST:PORT); a taken port is an error",
    )
    parser.add_argument(
        "--zenoh-plant",
        action="append",
        default=None,
        metavar="NAME",
        help="give plant NAME a bus user of its own (repeatable; bus/plants/NAME in the data directory, "
        "made once): the node presenting it may serve only NAME and see only NAME's runs",
    )
    parser.add_argument(
        "--config",
        default=None,
        help="TOML settings file (default $QUADFTC_CONFIG or "
        "~/.config/quadftc/settings.toml); the token goes there or in "
        "$QUADFTC_TOKEN",
    )


def _live_runs(text: str) -> int:
    """--max-live-runs: checked here, so a wrong count is a one-line usage error (the bounds are
    the setting's own, read when the flag is given: `quadftc --help` imports no settings)."""
    from quadftc.api.settings import MAX_LIVE_RUNS_RANGE

    lo, hi = MAX_LIVE_RUNS_RANGE
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if not lo <= n <= hi:
        raise argparse.ArgumentTypeError(f"{n} runs: give {lo} to {hi}")
    return n


def settings(args: argparse.Namespace):
    """The service's settings: the file and environment, with the command line laid over them."""
    import os

    if args.config:
        os.environ["QUADFTC_CONFIG"] = args.config  # read by the settings' file source
    from quadftc.api.settings import Settings

    given = {
        "host": args.host,
        "port": args.port,
        "data_dir": args.data,
        "viser_port": args.viser_port,
        "max_live_runs": args.max_live_runs,
        "zenoh_listen": args.zenoh_listen,
        "zenoh_plants": args.zenoh_plant,
    }
    result = Settings(**{k: v for k, v in given.items() if v is not None})
    return result.model_copy(update={"viser_port": None}) if args.no_view else result


def main(args: argparse.Namespace, demo: bool = False) -> int:
    """Serve with the 3D view plugged in (quadftc.viz.wiring); `demo` also flies the paper's fault."""
    from quadftc.api.server import serve
    from quadftc.store.sqlite import Store
    from quadftc.viz.wiring import view_options

    given = settings(args)
    Store.check_free(given.db_path)  # a service already on this data: one line, before uvicorn starts
    return serve(given, demo=demo, **view_options(given))
