"""`quadftc router [--listen EP ...]`: a Zenoh router for distributed set-ups.

A Python session in mode "router" (multicast scouting off, like every quadftc session); a stock
zenohd on the same endpoint does the same job. Participants connect to it in client or peer mode.
With --credentials it routes only for sessions that present that file's pair; beyond loopback it
listens only on tls/ endpoints, with credentials.
"""

from __future__ import annotations

import argparse
import sys

from quadftc.cli import bus_options


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--listen",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="where participants connect (default tcp/127.0.0.1:7447; beyond loopback only tls/...)",
    )
    bus_options.configure(parser)


def main(args: argparse.Namespace) -> int:
    """Route until SIGINT or SIGTERM; exit status 0 (2 for options that do not fit)."""
    from quadftc.bus.session import DEFAULT_ROUTER_ENDPOINT, BusConfig, block_termination_signals, open_session

    listen = tuple(args.listen) or (DEFAULT_ROUTER_ENDPOINT,)
    try:
        auth, tls = bus_options.security(args, listen, ())
    except ValueError as exc:
        print(f"quadftc router: {exc}", file=sys.stderr)
        return 2
    wait_for_signal = block_termination_signals()
    cfg = BusConfig(mode="router", listen=listen, auth=auth, tls=tls)
    with open_session(cfg) as session:
        print(f"quadftc router {session.zid()} listening on {', '.join(cfg.listen)}", flush=True)
        wait_for_signal()
    return 0
