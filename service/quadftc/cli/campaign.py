"""`quadftc campaign FILE`: fly a fault campaign (TOML or JSON) on Dask and write its results."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", help="the campaign file (.toml, or JSON)")
    parser.add_argument("--out", default=None, help="output folder (default out/campaigns/NAME)")
    parser.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="a running Dask scheduler, e.g. tcp://host:8786 (default: an embedded local cluster)",
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=None,
        help="local worker processes (default: the usable cores); with --scheduler, wait for this many",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")


def main(args: argparse.Namespace) -> int:
    from quadftc.campaign.run import run_campaign
    from quadftc.campaign.spec import flights, load

    if args.workers is not None and args.workers < 1:
        print("quadftc campaign: --workers must be at least 1", file=sys.stderr)
        return 2
    path = Path(args.file)
    try:
        campaign = load(path)
        flights(campaign)  # every flight checked before a worker starts
    except FileNotFoundError:
        print(f"quadftc campaign: no such file: {args.file}", file=sys.stderr)
        return 2
    except ValueError as exc:
        print(f"quadftc campaign: {path.name}: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out) if args.out else Path("out") / "campaigns" / campaign.name
    try:
        summary = run_campaign(
            campaign, out, path.parent, scheduler=args.scheduler, workers=args.workers, progress=not args.no_progress
        )
    except (OSError, TimeoutError) as exc:
        print(f"quadftc campaign: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"quadftc campaign: interrupted; run it again to fly what is left (kept in {out})", file=sys.stderr)
        return 130
    outcomes = ", ".join(f"{n} {k}" for k, n in sorted(summary["outcomes"].items()))
    print(
        f"quadftc campaign: {summary['flights']} flights ({summary['resumed']} kept from before), "
        f"{summary['failed']} failed, {summary['wall_s']:.1f} s on {summary['engine']['workers']} worker(s); "
        f"{outcomes}; wrote {out}/{summary['results']}, summary.json and {len(summary['figures'])} figures",
        file=sys.stderr,
    )
    return 1 if summary["failed"] else 0
