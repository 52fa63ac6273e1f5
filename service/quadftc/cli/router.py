"""`quadftc router`: a Zenoh router for distributed set-ups."""

from __future__ import annotations

import argparse


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--listen", action="append", default=[])


def main(args: argparse.Namespace) -> int:
    """Route until SIGINT or SIGTERM; exit status 0."""
    from quadftc.bus.router import router_config
    from quadftc.bus.session import block_termination_signals, open_session

    wait_for_signal = block_termination_signals()
    cfg = router_config(tuple(args.listen))
    with open_session(cfg) as session:
        print(f"quadftc router {session.zid()} listening on {', '.join(cfg.listen)}", flush=True)
        wait_for_signal()
    return 0
