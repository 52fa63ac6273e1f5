"""A short scheduler slice for a process that must wake on time.

Linux's fair scheduler (EEVDF, 6.6 on) gives each task a slice, and from 6.12 a task may ask for
its own (sched_setattr's sched_runtime, 0.1 to 100 ms). A task woken with a shorter slice than the
one running may take the CPU at once instead of waiting for the other's slice to end (up to 3 ms
on 2 CPUs): what a real-time run needs when it wakes to hand out a row on the tick, beside a
service whose threads compute in bursts. The ask needs no privilege and changes no share of the
CPU. Elsewhere (other systems, other architectures, older kernels that do not read the field for
this policy) it does nothing.
"""

from __future__ import annotations

import ctypes
import os
import platform
import struct

# sched_setattr's number per architecture (Linux's syscall tables); others: not asked
_SYSCALL = {"x86_64": 314, "aarch64": 274}
# struct sched_attr as the kernel first defined it (48 bytes): size, policy, flags, nice,
# priority, runtime [ns], deadline, period
_ATTR = struct.Struct("<IIQiIQQQ")
_SCHED_OTHER = 0
MIN_SLICE_NS = 100_000  # the kernel's lower bound for a fair task's slice


def ask_slice(ns: int = MIN_SLICE_NS) -> bool:
    """Ask for a slice of `ns` for the calling thread (threads it starts later inherit it); True if
    the kernel took the ask. Its niceness is kept."""
    number = _SYSCALL.get(platform.machine())
    if number is None or not hasattr(os, "getpriority"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        nice = os.getpriority(os.PRIO_PROCESS, 0)
    except OSError:
        return False
    attr = ctypes.create_string_buffer(_ATTR.pack(_ATTR.size, _SCHED_OTHER, 0, nice, 0, ns, 0, 0))
    return int(libc.syscall(number, 0, attr, 0)) == 0
