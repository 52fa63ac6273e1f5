"""A campaign's results on disk: flights.jsonl grows by one line per finished flight (what an
interrupted campaign resumes from), results.parquet (results.csv where pyarrow is absent) holds
one row per flight once the campaign ends."""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Iterable
from pathlib import Path
from typing import Any

LOG_NAME = "flights.jsonl"
PARQUET, CSV = "results.parquet", "results.csv"
NOT_FINISHED = ("error",)  # a flight that raised is flown again on resume; a failed run is a result


def value_columns(values: dict[str, Any]) -> dict[str, Any]:
    """A flight's varied values as scalar columns (a vector's components as name[0], name[1], ...)."""
    cols: dict[str, Any] = {}
    for name, v in values.items():
        if isinstance(v, list):
            cols.update({f"{name}[{i}]": x for i, x in enumerate(v)})
        else:
            cols[name] = v
    return cols


def flat_row(values: dict[str, Any], flown: dict[str, Any]) -> dict[str, Any]:
    """One results row: flight, key, the varied values, status, every metrics key, outcome."""
    row: dict[str, Any] = {"flight": flown["flight"], "key": flown["key"], **value_columns(values)}
    row.update({k: flown[k] for k in ("status", "error", "wall_s", "worker")})
    for name, v in flown["metrics"].items():
        # lists (constraints_violated, ...) and mappings as JSON text: one typed column each
        row[name] = json.dumps(v) if isinstance(v, (list, dict)) else v
    row["outcome"], row["outcome_reason"] = flown["outcome"], flown["outcome_reason"]
    return row


class ResultLog:
    """flights.jsonl of one output folder: appended as flights finish, read back on resume."""

    def __init__(self, folder: Path):
        self.path = folder / LOG_NAME

    def finished(self, keys: Iterable[str]) -> dict[str, dict[str, Any]]:
        """The logged flights among `keys`, by key (the last line of a key wins; a torn last
        line, from a campaign killed mid-write, is skipped)."""
        wanted = set(keys)
        out: dict[str, dict[str, Any]] = {}
        if not self.path.exists():
            return out
        for line in self.path.read_text(encoding="utf-8").splitlines():
            try:
                row = json.loads(line)
            except json.JSONDecodeError:
                continue
            if row.get("key") in wanted and row.get("status") not in NOT_FINISHED:
                out[row["key"]] = row
        return out

    def append(self, row: dict[str, Any]) -> None:
        with self.path.open("a", encoding="utf-8") as fh:
            fh.write(json.dumps(row, allow_nan=True) + "\n")
            fh.flush()


def write_table(folder: Path, rows: list[dict[str, Any]]) -> Path:
    """results.parquet (or results.csv without pyarrow), rows in flight order."""
    rows = sorted(rows, key=lambda r: r["flight"])
    columns = list(dict.fromkeys(k for r in rows for k in r))
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return _write_csv(folder / CSV, rows, columns)
    table = pa.table({c: [_finite(r.get(c)) for r in rows] for c in columns})
    pq.write_table(table, folder / PARQUET)
    return folder / PARQUET


def _finite(v: Any) -> Any:
    return None if isinstance(v, float) and not math.isfinite(v) else v


def _write_csv(path: Path, rows: list[dict[str, Any]], columns: list[str]) -> Path:
    with path.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=columns)
        writer.writeheader()
        writer.writerows(rows)
    return path


def read_table(path: Path) -> list[dict[str, Any]]:
    """The rows of a results file (parquet or CSV)."""
    if path.suffix == ".parquet":
        import pyarrow.parquet as pq

        return list(pq.read_table(path).to_pylist())
    with path.open(newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))
