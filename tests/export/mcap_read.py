"""Reading an exported MCAP back with the `mcap` library's own reader (no code of ours)."""

from __future__ import annotations

import csv
import io
import json
import math
from collections import defaultdict

import numpy as np
from mcap.reader import make_reader

from quadftc.sim.telemetry import COLUMNS


def read_messages(data: bytes) -> dict[str, list[tuple[int, dict]]]:
    """topic -> [(log time in ns, decoded JSON message)], in file order."""
    out: dict[str, list[tuple[int, dict]]] = defaultdict(list)
    reader = make_reader(io.BytesIO(data))
    for schema, channel, message in reader.iter_messages():
        assert channel.message_encoding == "json" and schema is not None and schema.encoding == "jsonschema"
        out[channel.topic].append((message.log_time, json.loads(message.data)))
    return out


def _value(cell) -> float:
    if cell is None:
        return math.nan
    if isinstance(cell, str):
        return float(cell.replace("Infinity", "inf"))
    return float(cell)


def table_from_mcap(data: bytes) -> np.ndarray:
    """The telemetry table rebuilt from the /quadftc/* channels: one row per step, COLUMNS order."""
    messages = read_messages(data)
    groups = [t for t in messages if t.startswith("/quadftc/")]
    n = len(messages["/quadftc/state"])
    table = np.full((n, len(COLUMNS)), -12345.0)  # a value no column holds: a gap shows
    seen: set[str] = set()
    for topic in groups:
        assert len(messages[topic]) == n, topic
        for i, (_, msg) in enumerate(messages[topic]):
            for name, cell in msg.items():
                table[i, COLUMNS.index(name)] = _value(cell)
        seen |= set(messages[topic][0][1])
    assert seen == set(COLUMNS), "every telemetry column is in exactly one channel"
    return table


def table_from_csv(text: str) -> np.ndarray:
    rows = list(csv.reader(io.StringIO(text)))
    assert tuple(rows[0]) == COLUMNS
    return np.array([[math.nan if c == "" else float(c) for c in r] for r in rows[1:]], dtype=float).reshape(
        -1, len(COLUMNS)
    )


def assert_same_table(a: np.ndarray, b: np.ndarray) -> None:
    """Equal value for value, bit for bit (NaN where the other is NaN): both come from one float64."""
    assert a.shape == b.shape
    np.testing.assert_array_equal(a, b)
