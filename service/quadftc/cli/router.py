"""`quadftc router [--listen EP ...]`: a Zenoh router for distributed set-ups.

A Python session in mode "router" (multicast scouting off, like every quadftc session); a stock
zenohd on the same endpoint does the same job. Participants connect to it in client or peer mode.
"""

from __future__ import annotations

import argparse


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--listen", action="append", default=[])


def main(args: argparse.Namespace) -> int:
    """Route until SIGINT or SIGTERM; exit status 0."""
    from quadftc.bus.session import DEFAULT_ROUTER_ENDPOINT, BusConfig, block_termination_signals, open_session

    wait_for_signal = block_termination_signals()
    cfg = BusConfig(mode="router", listen=tuple(args.listen) or (DEFAULT_ROUTER_ENDPOINT,))
    with open_session(cfg) as session:
        print(f"quadftc router {session.zid()} listening on {', '.join(cfg.listen)}", flush=True)
        wait_for_signal()
    return 0
