"""How the service plugs the 3D view in: the create_app / serve options that build a FlightView on
settings.viser_port in the app's lifespan and give its GUI the run manager's actions."""

from __future__ import annotations

from typing import TYPE_CHECKING

from quadftc.api.parts import ViewerActionsFactory, ViewerFactory
from quadftc.api.settings import Settings

if TYPE_CHECKING:  # viser is loaded only when the view is on
    from quadftc.viz.view import FlightView


def make_view(settings: Settings) -> FlightView | None:
    """The viser view on 127.0.0.1:settings.viser_port (the lifespan starts and stops it); None when it is off."""
    if settings.viser_port is None:
        return None
    from quadftc.viz.view import FlightView

    # viser itself checks no Origin and no token: it listens on loopback only, and browsers reach it
    # through the service's port (/view/), behind the service's checks
    return FlightView(host="127.0.0.1", port=settings.viser_port, start=False)


def view_options(settings: Settings) -> dict[str, ViewerFactory | ViewerActionsFactory]:
    """The app options of the view: none when it is off (settings.viser_port None)."""
    if settings.viser_port is None:
        return {}
    from quadftc.viz.service_actions import RunManagerActions

    return {"viewer_factory": make_view, "viewer_actions": RunManagerActions}
