"""CPU affinity for lock-step co-simulation.

In lock-step only one participant computes at a time: the plant steps while the controller waits,
then the other way round. A wake-up across CPUs can cost more than the work of a step (notably on
small virtual machines), and a lock-step step has two of them. Pinning the controller's process,
and with it the plant process it spawns, to one CPU removes them (`quadftc bench cosim` and
`quadftc bench bus` fly pinned and unpinned). Only for batch runs; a long-lived service keeps all
its CPUs.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager


def _threads() -> list[int]:
    try:
        return [int(tid) for tid in os.listdir("/proc/self/task")]
    except OSError:
        return [0]  # no /proc: the calling thread only


def _set(cpus: set[int]) -> None:
    for tid in _threads():
        try:
            os.sched_setaffinity(tid, cpus)
        except OSError:  # a thread that ended meanwhile, or a mask this machine refuses
            pass


@contextmanager
def pinned(cpu: int | None) -> Iterator[None]:
    """Pin every thread of this process (and what it starts meanwhile) to `cpu`; None: no-op."""
    if cpu is None or not hasattr(os, "sched_setaffinity"):
        yield
        return
    before = os.sched_getaffinity(0)
    if cpu not in before:
        raise ValueError(f"CPU {cpu} is not available to this process (allowed: {sorted(before)})")
    _set({cpu})
    try:
        yield
    finally:
        _set(before)


def pin_process(cpu: int) -> None:
    """Pin every thread of this process, and what it starts from now on, to `cpu` for good."""
    if hasattr(os, "sched_setaffinity"):
        _set({cpu})


def default_cpu() -> int | None:
    """The CPU a batch lock-step run pins to: the first one this process may use."""
    return min(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None
