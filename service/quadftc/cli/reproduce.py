"""`quadftc reproduce`: every Section 6 study, as figures, report.md and metrics.json."""

from __future__ import annotations

import argparse
import shlex
import sys
import time


def configure(parser: argparse.ArgumentParser) -> None:
    from quadftc.reproduce import FIGURE_FORMATS  # the package's own module only: no matplotlib, no flights

    parser.add_argument("--out", default="out/reproduce", help="output folder (default out/reproduce)")
    parser.add_argument("--quick", action="store_true", help="a small version: coarse sweep, fewer initial positions")
    parser.add_argument("--jobs", type=int, default=None, help="worker processes (default: the usable cores)")
    parser.add_argument(
        "--transport",
        choices=["inproc", "zenoh"],
        default="zenoh",
        help="zenoh lock-step (default) or the in-process driver: the same numbers, another wall time",
    )
    parser.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="fly on a running Dask scheduler's workers, e.g. tcp://host:8786 (default: a local cluster of --jobs)",
    )
    parser.add_argument("--fmu", default=None, help="the quadrotor FMU to fly (default: the built-in one)")
    parser.add_argument(
        "--format",
        choices=FIGURE_FORMATS,
        default=FIGURE_FORMATS[0],
        help="figure files: png (default), svg or pdf (vector, for papers)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    parser.add_argument(
        "--publish",
        default=None,
        metavar="REPO",
        help="also write the README figures (REPO/web/figures) and README section",
    )


def main(args: argparse.Namespace) -> int:
    from quadftc.reproduce.pipeline import reproduce
    from quadftc.sim.core import RunStatus

    if args.jobs is not None and args.jobs < 1:
        print("quadftc reproduce: --jobs must be at least 1", file=sys.stderr)
        return 2
    start = time.perf_counter()
    argv = (
        ["quadftc", "reproduce", "--out", args.out]
        + (["--quick"] if args.quick else [])
        + (["--jobs", str(args.jobs)] if args.jobs else [])
        + ["--transport", args.transport]
        + (["--format", args.format] if args.format != "png" else [])
    )
    doc = reproduce(
        args.out,
        quick=args.quick,
        jobs=args.jobs,
        transport=args.transport,
        fmu_path=args.fmu,
        progress=not args.no_progress,
        publish=args.publish,
        command=shlex.join(argv),
        scheduler=args.scheduler,
        figure_format=args.format,
    )
    failed = [n for n, r in doc["runs"].items() if r["status"] != RunStatus.finished]
    print(
        f"quadftc reproduce: {doc['meta']['n_runs']} flights ({doc['transport']['name']}), "
        f"{time.perf_counter() - start:.1f} s; wrote {args.out}/report.md, metrics.json and "
        f"{len(doc['figures'])} figures" + (f"; {len(failed)} run(s) did not finish" if failed else ""),
        file=sys.stderr,
    )
    return 0
