"""The live 3D view (viser): one module, quadftc.viz.view, owns the viser server.

    view = FlightView(host, port, start=False)          # the service's lifespan calls start()/stop()
    view.actions = RunManagerActions(manager)            # GUI -> service (quadftc.viz.service_actions)
    view.on_run_started(run_info)                        # or (run_id, spec_dict, reference_path (n, 3))
    view.on_row(run_id, row); view.on_event(run_id, event); view.on_run_ended(run_id, status)

The hooks only buffer (on_row is a lock and a row copy); the view's own thread draws at 25 Hz in one
`server.atomic()` batch per frame. `FlightView` is imported lazily so that importing the package (for
the ViewerActions Protocol) does not load viser.
"""

from __future__ import annotations

from quadftc.viz.actions import ViewerActions

__all__ = ["FlightView", "ViewerActions"]


def __getattr__(name: str):
    if name == "FlightView":
        from quadftc.viz.view import FlightView

        return FlightView
    raise AttributeError(name)
