"""The engine that spreads flights over processes and hosts: Dask distributed.

`DaskEngine()` starts an embedded LocalCluster (one single-threaded worker process per usable
core: a flight is CPU-bound Python and native code); `DaskEngine(scheduler="tcp://host:8786")`
joins a running cluster (`dask scheduler` and `dask worker` on any hosts that can import
quadftc). The files the flights need travel as a worker plugin (quadftc.campaign.shipping).
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable, Iterable, Iterator
from typing import Any, Self

from distributed.diagnostics.plugin import WorkerPlugin

from quadftc.bus.affinity import pin_process
from quadftc.campaign.shipping import ShipFiles

CONNECT_TIMEOUT_S = 30.0


def default_workers() -> int:
    """The usable cores of this machine."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


class PinWorkers(WorkerPlugin):
    """Each worker of the embedded cluster on a CPU of its own (worker i on the i-th usable CPU,
    round robin). A lock-step flight over Zenoh hands every step from the controller to the plant
    and back; across CPUs each hand-off is a wake-up on another core, which on a small machine
    costs more than the step (quadftc.bus.affinity), and two unpinned workers also trade cores.
    Only for the local cluster: the workers of a running scheduler are placed by whoever started
    them."""

    name = "quadftc-pin-workers"

    def setup(self, worker) -> None:
        cpus = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
        if isinstance(worker.name, int) and cpus:
            pin_process(cpus[worker.name % len(cpus)])


class DaskEngine:
    """A Dask client on an embedded LocalCluster, or on the cluster at `scheduler`."""

    def __init__(self, scheduler: str | None = None, workers: int | None = None):
        from distributed import Client, LocalCluster

        if workers is not None and workers < 1:
            raise ValueError(f"workers must be at least 1, got {workers}")
        self.cluster = None
        if scheduler:
            self.client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
            if workers:
                self.client.wait_for_workers(workers, timeout=CONNECT_TIMEOUT_S)
        else:
            self.cluster = LocalCluster(
                n_workers=workers or default_workers(),
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",  # the embedded cluster takes no connections from other hosts
                dashboard_address="127.0.0.1:0",  # any free port: two clusters on one host do not collide
                silence_logs=logging.ERROR,
            )
            self.client = Client(self.cluster)
            self.client.register_plugin(PinWorkers())

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()
            self.cluster = None

    def describe(self) -> dict[str, Any]:
        """Which engine and workers flew the flights (for summary.json and the report)."""
        info = self.client.scheduler_info()
        workers = info.get("workers", {})
        return {
            "name": "dask",
            "cluster": "local" if self.cluster is not None else "scheduler",
            "scheduler": None if self.cluster is not None else info.get("address"),
            "workers": len(workers),
            "threads": sum(int(w.get("nthreads", 1)) for w in workers.values()),
        }

    def ship(self, plugin: ShipFiles) -> None:
        """Hand the files to every worker, present and future (a no-op for a set already there)."""
        self.client.register_plugin(plugin)

    def map_unordered(self, fn: Callable[[Any], Any], items: Iterable[Any]) -> Iterator[tuple[Any, Any]]:
        """(item, fn(item)) as each finishes; a task whose worker died every time it was tried
        comes back as the exception that says so."""
        from distributed import as_completed

        futures = {self.client.submit(fn, item, pure=False): item for item in items}
        try:
            for future in as_completed(futures):
                try:
                    yield futures[future], future.result()
                except Exception as exc:  # KilledWorker and the like: the flight is reported, not lost
                    yield futures[future], exc
        finally:
            self.client.cancel([f for f in futures if not f.done()])
