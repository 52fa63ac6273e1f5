"""ViewerActions over the API's run manager (quadftc.api.runs.RunManager): the lifespan plugs the
view in with `view.actions = RunManagerActions(manager)` (quadftc.viz.wiring).
"""

from __future__ import annotations

import numpy as np
from pydantic import TypeAdapter

from quadftc.api.runs import RunManager
from quadftc.api.schemas import RunCreate
from quadftc.sim.scenario import FaultSpec
from quadftc.types import FloatArray

_FAULT: TypeAdapter[FaultSpec] = TypeAdapter(FaultSpec)


class RunManagerActions:
    """With a token configured (settings.auth_enabled) the view is read-only: viser has no
    authentication, so its GUI must not start runs or inject faults that the API guards."""

    def __init__(self, manager: RunManager) -> None:
        self.manager = manager
        settings = getattr(manager, "settings", None)
        self.read_only = bool(getattr(settings, "auth_enabled", False))

    def _writable(self) -> None:
        if self.read_only:
            raise PermissionError("this service requires a token for changes: use the API or the dashboard")

    def start_run(self, preset_name: str, mode: str = "realtime", speed: float = 1.0) -> str:
        self._writable()
        # The GUI's mode is any string: the request model validates it (an unknown one is shown as the error).
        request = RunCreate.model_validate({"scenario": preset_name, "mode": mode, "speed": speed})
        record = self.manager.create(request)
        return str(record["id"])

    def inject_fault(self, run_id: str, fault: dict) -> dict:
        self._writable()
        return self.manager.add_fault(run_id, _FAULT.validate_python(fault))

    def list_runs(self) -> list[dict]:
        return [
            {
                "id": r["id"],
                "status": r["status"],
                "scenario": r.get("name", ""),
                "outcome": (r.get("metrics") or {}).get("outcome"),
                "outcome_reason": (r.get("metrics") or {}).get("outcome_reason"),
            }
            for r in self.manager.list()
        ]

    def telemetry(self, run_id: str) -> FloatArray:
        rows, _total = self.manager.telemetry(run_id, 0, None)
        return np.asarray(rows, dtype=float)

    def events(self, run_id: str) -> list[dict]:
        return list(self.manager.events(run_id))
