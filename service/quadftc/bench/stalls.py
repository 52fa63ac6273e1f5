"""The machine's own stalls, the baseline every real-time figure is read against.

A bare 1 ms sleep loop, nothing else running in its process: every gap above a threshold is a
stall no controller could have avoided. A virtual machine may stall every process for tens to
hundreds of milliseconds (the host runs something else), and no service keeps a deadline through
that. `StallMonitor` runs the loop in a process of its own beside the runs being measured; with
`first_in_line` it asks for the real-time FIFO class (allowed for root or with CAP_SYS_NICE), so
that the gaps it sees are the machine's, not the wait for a core the measured runs keep busy: a
normal-priority loop on a saturated machine would see the runs' own load as stalls and excuse it.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time


def sleep_loop_stalls(seconds: float = 20.0, threshold_ms: float = 5.0) -> dict:
    """The loop itself, in this process: {seconds, threshold_ms, stalls, stall_max_ms,
    stalls_over_20ms, gaps_ms (every gap above the threshold)}."""
    gaps = []
    last = time.perf_counter()
    end = last + seconds
    while last < end:
        time.sleep(0.001)
        now = time.perf_counter()
        if now - last > threshold_ms / 1e3:
            gaps.append((now - last) * 1e3)
        last = now
    return {
        "seconds": seconds,
        "threshold_ms": threshold_ms,
        "stalls": len(gaps),
        "stall_max_ms": max(gaps, default=0.0),
        "stalls_over_20ms": sum(g > 20.0 for g in gaps),
        "gaps_ms": gaps,
    }


def first_in_line() -> str:
    """Put this process in the FIFO real-time class if allowed: "fifo", else "normal"."""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
        return "fifo"
    except (AttributeError, PermissionError, OSError):  # not Linux, or not allowed
        return "normal"


def _monitor_main(seconds: float, fifo: bool) -> None:
    priority = first_in_line() if fifo else "normal"
    print(json.dumps({**sleep_loop_stalls(seconds), "priority": priority}))


class StallMonitor:
    """The sleep loop in a child process for `seconds` from now; result() waits for its report
    ({... of sleep_loop_stalls, priority: "fifo" or "normal"})."""

    def __init__(self, seconds: float, first_in_line: bool = True):
        code = f"from quadftc.bench.stalls import _monitor_main; _monitor_main({float(seconds)!r}, {first_in_line!r})"
        self.seconds = seconds
        self._proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)

    def result(self, timeout: float = 60.0) -> dict:
        out, _ = self._proc.communicate(timeout=self.seconds + timeout)
        if self._proc.returncode != 0:
            raise RuntimeError(f"the stall monitor failed (exit code {self._proc.returncode})")
        return json.loads(out)

    def close(self) -> None:
        if self._proc.poll() is None:
            self._proc.kill()
            self._proc.wait()


def excused_steps(gaps_ms: list[float], dt_ms: float = 20.0) -> int:
    """Steps a paced run may miss because of the machine's stalls: the ones due during each stall
    longer than a step, and the one after it."""
    return sum(math.ceil(g / dt_ms) + 1 for g in gaps_ms if g > dt_ms)
