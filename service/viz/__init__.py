"""The live 3D view (viser): one module, service.viz.view, owns the viser server.

`FlightView` is imported lazily so that importing the package (e.g. for the ViewerActions
Protocol) does not load viser.
"""

from __future__ import annotations

from service.viz.actions import ViewerActions

__all__ = ["FlightView", "ViewerActions"]


def __getattr__(name: str):
    if name == "FlightView":
        from service.viz.view import FlightView

        return FlightView
    raise AttributeError(name)
