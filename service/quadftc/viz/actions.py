"""What the 3D view asks of the service: the small interface its GUI actions call back into.

The service implements this (any object with these methods will do, it is a structural Protocol)
and passes it as `FlightView(actions=...)`. The view calls these from viser's callback threads,
never from the control loops, so they may block briefly (a start or an injection is one request).
Errors are raised as exceptions; the view shows their message to the user who clicked.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from quadftc.types import FloatArray


@runtime_checkable
class ViewerActions(Protocol):
    def start_run(self, preset_name: str, mode: str = "realtime", speed: float = 1.0) -> str:
        """Start a run of the named scenario preset (quadftc.sim.presets); returns its run id.
        mode: "realtime" (paced to wall clock x speed) or "lockstep" (as fast as it flies).

        The service then calls the view's on_run_started / on_row / on_event / on_run_ended hooks
        for it, as for a run started over REST."""
        ...

    def inject_fault(self, run_id: str, fault: dict) -> dict:
        """Schedule a fault on a running run. `fault` is a FaultSpec as JSON, e.g.
        {"kind": "rotor_loe", "rotor": 1, "effectiveness": 0.6, "at_s": None} (None = now).
        Returns the event record {"kind", "k", "t", "params"} (the service also calls on_event)."""
        ...

    def list_runs(self) -> list[dict]:
        """The runs the service knows, newest last: dicts with at least "id" and "status"
        (optionally "scenario")."""
        ...

    def telemetry(self, run_id: str) -> FloatArray:
        """All telemetry rows of a run, shape (n, len(quadftc.sim.telemetry.COLUMNS)), for replay."""
        ...


# Optional: a true `read_only` attribute disables the GUI's start and fault buttons (e.g. when the
# service requires a token: viser itself has no authentication); an `events(run_id)` method (the
# run's event records) gives a run picked for replay that this view did not watch its fault markers.
