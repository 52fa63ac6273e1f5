"""A run's telemetry and events as a file: MCAP (Foxglove), CSV or JSON.

One module for every way out of the service: GET /api/runs/{id}/telemetry?format=mcap,
`quadftc export RUN_ID`, and `quadftc run --mcap FILE` all write through `write_run`.
"""

from __future__ import annotations

import io
import json
from typing import IO, Literal

from quadftc.export.mcap_log import write_mcap
from quadftc.export.run_log import RunLog
from quadftc.sim.telemetry import Telemetry

Format = Literal["mcap", "csv", "json"]
FORMATS: tuple[Format, ...] = ("mcap", "csv", "json")
MEDIA_TYPES: dict[Format, str] = {"mcap": "application/x-mcap", "csv": "text/csv", "json": "application/json"}

__all__ = ["FORMATS", "MEDIA_TYPES", "Format", "RunLog", "write_run"]


def write_run(log: RunLog, fmt: Format, out: IO[bytes]) -> None:
    """The run in format `fmt` into the binary stream `out`."""
    if fmt == "mcap":
        write_mcap(log, out)
        return
    text = io.TextIOWrapper(out, encoding="utf-8", newline="")
    try:
        if fmt == "csv":
            table = Telemetry(len(log.rows))
            for r in log.rows:
                table.append(r)
            table.to_csv(text)
        elif fmt == "json":
            json.dump(log.json_document(), text, allow_nan=False)
            text.write("\n")
        else:
            raise ValueError(f"unknown export format {fmt!r} (one of {', '.join(FORMATS)})")
    finally:
        text.flush()
        text.detach()  # `out` stays open: it belongs to the caller
