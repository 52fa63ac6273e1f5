"""How a run stands: one `RunStatus` for the engines, the store, the API, the verdict and the view."""

from __future__ import annotations

from enum import StrEnum


class RunStatus(StrEnum):
    """How a run stands. A StrEnum, so a status reads as its value wherever it is formatted.
    `lost`: the run ended early because the vehicle was lost (quadftc.sim.watch)."""

    created = "created"
    running = "running"
    finished = "finished"
    stopped = "stopped"
    failed = "failed"
    lost = "lost"


LIVE_STATUSES = (RunStatus.created.value, RunStatus.running.value)  # a run not yet ended


class RunEnded(ValueError):
    """A fault came as the run ended: nothing was applied. A conflict with the run's state, not a
    bad fault (an engine's add_fault raises plain ValueError for those)."""
