"""`quadftc export RUN_ID`: one stored run as MCAP (opens in Foxglove), CSV or JSON."""

from __future__ import annotations

import argparse
import io
import os
import sys
from pathlib import Path

FORMAT_HELP = "mcap: Foxglove (3D path, plots, events as log); csv: the telemetry table; json: rows, events, metrics"


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("run_id", metavar="RUN_ID", help="the run's id, as GET /api/runs lists it")
    parser.add_argument("--format", choices=["mcap", "csv", "json"], default="mcap", help=FORMAT_HELP)
    parser.add_argument("--out", default=None, help="file to write (default: RUN_ID.FORMAT here; '-': stdout)")
    parser.add_argument(
        "--data", default=None, help="the service's data directory (default: QUADFTC_DATA or the user data folder)"
    )


def main(args: argparse.Namespace) -> int:
    from quadftc.api.event_text import with_description
    from quadftc.api.settings import Settings
    from quadftc.export import RunLog
    from quadftc.store.sqlite import Store

    settings = Settings() if args.data is None else Settings(data_dir=Path(args.data))
    store = Store(settings.db_path, read_only=True)
    try:
        store.open()
    except FileNotFoundError:
        return _fail(f"no quadftc data in {settings.data_dir} (is --data the service's data directory?)")
    try:
        record = store.get_run(args.run_id)
        if record is None:
            return _fail(f"no run {args.run_id!r} in {settings.data_dir}")
        log = RunLog(
            run_id=record["id"],
            rows=store.rows(record["id"], record["columns"]),
            events=[with_description(e) for e in store.events(record["id"])],
            name=record["name"],
            status=record["status"],
            metrics=record["metrics"] or {},
        )
    finally:
        store.close()
    return write_log(log, args.format, args.out or f"{log.run_id}.{args.format}")


def write_log(log, fmt, out: str) -> int:
    """Write the export to the file `out` ('-': stdout) and name the file on stdout's last line."""
    from quadftc.export import write_run

    if out == "-":
        # made in memory first, as the API makes it (the rows are in memory already): MCAP's writer
        # asks its stream where it is (tell), which a pipe cannot say
        buffer = io.BytesIO()
        write_run(log, fmt, buffer)
        try:
            sys.stdout.buffer.write(buffer.getbuffer())
            sys.stdout.buffer.flush()
        except BrokenPipeError:
            # the reader took what it wanted and left (`| head`): no error of the export's; stdout
            # goes to /dev/null so that the interpreter's last flush does not fail again
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    try:
        with open(out, "wb") as fh:
            write_run(log, fmt, fh)
    except OSError as exc:
        return _fail(f"cannot write {out}: {exc.strerror}")
    print(out)  # the written file, as the last line
    return 0


def _fail(message: str) -> int:
    print(f"quadftc export: {message}", file=sys.stderr)
    return 2
