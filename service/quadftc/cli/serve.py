"""`quadftc serve`: the co-simulation service (HTTP API, dashboard, 3D view)."""

from __future__ import annotations

import argparse


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--host", default=None, help="address to bind (default 127.0.0.1, $QUADFTC_HOST)")
    parser.add_argument("--port", type=int, default=None, help="HTTP port (default 8000; 0: any free port)")
    parser.add_argument("--data", default=None, help="data directory (default $QUADFTC_DATA or ~/.local/share/quadftc)")
    parser.add_argument(
        "--viser-port", type=int, default=None, help="port of the 3D view (default 8080; 0: any free port)"
    )
    parser.add_argument("--no-view", action="store_true", help="serve without the 3D view")
    parser.add_argument(
        "--config",
        default=None,
        help="TOML settings file (default $QUADFTC_CONFIG or "
        "~/.config/quadftc/settings.toml); the token goes there or in "
        "$QUADFTC_TOKEN",
    )


def settings(args: argparse.Namespace):
    """The service's settings: the file and environment, with the command line laid over them."""
    import os

    if args.config:
        os.environ["QUADFTC_CONFIG"] = args.config  # read by the settings' file source
    from quadftc.api.settings import Settings

    given = {"host": args.host, "port": args.port, "data_dir": args.data, "viser_port": args.viser_port}
    result = Settings(**{k: v for k, v in given.items() if v is not None})
    return result.model_copy(update={"viser_port": None}) if args.no_view else result


def main(args: argparse.Namespace, demo: bool = False) -> int:
    """Serve with the 3D view plugged in (quadftc.viz.wiring); `demo` also flies the paper's fault."""
    from quadftc.api.server import serve
    from quadftc.viz.wiring import view_options

    given = settings(args)
    return serve(given, demo=demo, **view_options(given))
