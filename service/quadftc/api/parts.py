"""Seams for the long-lived parts other issues deliver: the 3D view (viser) and the embedded Zenoh peer.

The app's lifespan owns each part: it builds it, calls `start()` (if it has one) before serving and
`stop()` (if it has one) after every run has ended. Until the parts exist, the makers return None.
"""

from __future__ import annotations

import logging
from typing import Protocol, runtime_checkable

import numpy as np

from quadftc.api.settings import Settings

log = logging.getLogger(__name__)


@runtime_checkable
class Viewer(Protocol):
    """Live view of the runs. Hooks are called from the runs' worker threads and must return quickly
    (queue the work); an exception is logged and counted, never allowed to end a run."""

    url: str | None

    def on_run_started(self, run) -> None:
        """`run` is a service.api.runs.RunInfo (id, spec, mode, speed, dt, n_steps, plant)."""

    def on_row(self, run_id: str, row: np.ndarray) -> None:
        """One telemetry row of step k, in service.sim.telemetry.COLUMNS order."""

    def on_event(self, run_id: str, event: dict) -> None:
        """An event as the API publishes it (id, kind, k, t, params, source, created_at)."""

    # Optional: on_run_ended(run_id, status) once a run has ended and its data are stored;
    # an `actions` attribute, which the lifespan sets to the service's ViewerActions.


def make_viewer(settings: Settings) -> Viewer | None:
    """The viser view (service.viz) on settings.viser_port; None when it is off (viser_port None)."""
    if settings.viser_port is None:
        return None
    try:
        from quadftc.viz.view import FlightView
    except ImportError as exc:  # the view is its own issue: the service runs without it
        log.warning("3D view unavailable (%s); serving without it", exc)
        return None
    return FlightView(host=settings.host, port=settings.viser_port, start=False)


def viewer_actions(manager):
    """What the view's GUI calls back into (start a preset, inject a fault, replay); None if unavailable."""
    try:
        from quadftc.viz.service_actions import RunManagerActions
    except ImportError as exc:
        log.warning("3D view actions unavailable (%s): the view only watches", exc)
        return None
    return RunManagerActions(manager)


def make_bus(settings: Settings):
    """The embedded Zenoh peer on settings.zenoh_listen / zenoh_connect, following remote plant nodes."""
    from quadftc.bus.directory import PlantDirectory
    from quadftc.bus.session import BusConfig

    return PlantDirectory(BusConfig(listen=tuple(settings.zenoh_listen), connect=tuple(settings.zenoh_connect)))
