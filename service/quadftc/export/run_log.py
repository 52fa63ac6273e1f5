"""What an export holds: one run's telemetry rows, its events and the facts about it."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from quadftc.sim.telemetry import COLUMNS
from quadftc.store.sqlite import finite_json
from quadftc.types import FloatArray


@dataclass(frozen=True)
class RunLog:
    """A run to export. `rows` has shape (n, len(COLUMNS)); an event is a dict with kind, k, t,
    params (and, where known, source and a one-line description)."""

    run_id: str
    rows: FloatArray
    events: list[dict[str, Any]] = field(default_factory=list)
    name: str = ""
    status: str = ""
    metrics: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.rows.ndim != 2 or self.rows.shape[1] != len(COLUMNS):
            raise ValueError(f"telemetry rows must have {len(COLUMNS)} columns, got shape {self.rows.shape}")

    def metadata(self) -> dict[str, str]:
        """The run's facts as strings (MCAP metadata holds strings only)."""
        return {
            "run_id": self.run_id,
            "scenario": self.name,
            "status": self.status,
            "metrics": json.dumps(finite_json(self.metrics), allow_nan=False),
        }

    def json_document(self) -> dict[str, Any]:
        """The run as one JSON document: the facts, the column names, rows as name -> value (null: NaN)."""
        return finite_json(
            {
                "run_id": self.run_id,
                "scenario": self.name,
                "status": self.status,
                "metrics": self.metrics,
                "columns": list(COLUMNS),
                "rows": [dict(zip(COLUMNS, r)) for r in np.asarray(self.rows).tolist()],
                "events": self.events,
            }
        )
