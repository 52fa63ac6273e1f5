"""The long-lived parts the app's lifespan owns besides the store: the embedded Zenoh peer, and the
live view of the runs, which the caller plugs in (the API does not know which view it is).

The lifespan builds each part, calls `start()` (if it has one) before serving and `stop()` (if it
has one) after every run has ended.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Protocol, runtime_checkable

from quadftc.api.settings import Settings
from quadftc.types import FloatArray

if TYPE_CHECKING:  # the run manager imports this module; the bus loads zenoh, wanted only when serving
    from quadftc.api.runs import RunInfo, RunManager
    from quadftc.bus.directory import PlantDirectory


@runtime_checkable
class Viewer(Protocol):
    """Live view of the runs. Hooks are called from the runs' worker threads and must return quickly
    (queue the work); an exception is logged and counted, never allowed to end a run."""

    @property
    def url(self) -> str | None:
        """Where a browser opens the view (printed at start-up), if it has an address."""

    def on_run_started(self, run: RunInfo) -> None:
        """The run's id, spec, mode, speed, dt, n_steps and plant."""

    def on_row(self, run_id: str, row: FloatArray) -> None:
        """One telemetry row of step k, in quadftc.sim.telemetry.COLUMNS order."""

    def on_event(self, run_id: str, event: dict) -> None:
        """An event as the API publishes it (id, kind, k, t, params, description, source, created_at)."""

    # Optional: on_run_ended(run_id, status, outcome, outcome_reason) once a run has ended and its
    # data are stored (the verdict of its metrics, quadftc.sim.verdict);
    # `upstream`, the loopback http address of a view the service serves at /view/ through its own
    # port (quadftc.api.view_proxy), behind its Host, Origin and token checks;
    # an `actions` attribute, which the lifespan sets to what `viewer_actions(manager)` returns.


# How the caller plugs a view in (create_app / serve options):
ViewerFactory = Callable[[Settings], Viewer | None]  # built in the lifespan, so its port is held only while serving
# The run manager -> what the view's GUI calls back into (the view's own interface: the API does not know it).
ViewerActionsFactory = Callable[["RunManager"], object]


def make_bus(settings: Settings) -> PlantDirectory:
    """The embedded Zenoh peer on settings.zenoh_listen / zenoh_connect, following remote plant
    nodes that authenticate with the service's bus credentials (quadftc.bus.directory.service_bus)."""
    from quadftc.bus.directory import PlantDirectory, service_bus

    cfg, credentials = service_bus(
        settings.zenoh_listen,
        settings.zenoh_connect,
        settings.bus_dir,
        credentials=settings.zenoh_credentials,
        tls_certificate=settings.zenoh_tls_certificate,
        tls_key=settings.zenoh_tls_key,
        tls_ca=settings.zenoh_tls_ca,
        plants=settings.zenoh_plants,
    )
    return PlantDirectory(cfg, credentials)
