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
import threading
import time
from collections.abc import Iterator


def _gaps_ms(seconds: float, threshold_ms: float) -> Iterator[float]:
    """A 1 ms sleep loop for `seconds`: each gap between two wake-ups longer than the threshold,
    in ms, as it happens (a wake-up that late is a stall of the machine, not of the loop)."""
    last = time.perf_counter()
    end = last + seconds
    while last < end:
        time.sleep(0.001)
        now = time.perf_counter()
        if now - last > threshold_ms / 1e3:
            yield (now - last) * 1e3
        last = now


def sleep_loop_stalls(seconds: float = 20.0, threshold_ms: float = 5.0) -> dict:
    """The loop itself, in this process: {seconds, threshold_ms, stalls, stall_max_ms,
    stalls_over_20ms, gaps_ms (every gap above the threshold)}."""
    gaps = list(_gaps_ms(seconds, threshold_ms))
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


def _monitor_main(seconds: float, fifo: bool, threshold_ms: float) -> None:
    """The monitor's process: a line of JSON for its priority, then one per gap as it happens
    ({"at": wall-clock time at the gap's end, "ms": its length}), until `seconds` or killed."""
    print(json.dumps({"priority": first_in_line() if fifo else "normal"}), flush=True)
    for gap_ms in _gaps_ms(seconds, threshold_ms):
        print(json.dumps({"at": time.time(), "ms": gap_ms}), flush=True)


class StallMonitor:
    """The sleep loop in a child process, from now for `seconds` (None: until stop()). The report
    (result() or stop()) has the keys of sleep_loop_stalls, `priority` ("fifo" or "normal"), and
    `gaps_at`: the wall-clock time (time.time()) each gap ended, so a caller can keep the stalls
    of a window of its own (within()).
    """

    def __init__(self, seconds: float | None = None, first_in_line: bool = True, threshold_ms: float = 5.0):
        limit = 24 * 3600.0 if seconds is None else float(seconds)
        args = f"{limit!r}, {first_in_line!r}, {threshold_ms!r}"
        code = f"from quadftc.bench.stalls import _monitor_main; _monitor_main({args})"
        self.seconds, self.threshold_ms = seconds, threshold_ms
        self._t0 = time.time()
        self._lines: list[dict] = []
        self._proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self._proc.stdout is not None  # stdout=PIPE
        for line in self._proc.stdout:
            self._lines.append(json.loads(line))

    def result(self, timeout: float = 60.0) -> dict:
        """The report once the loop ran its `seconds` (a monitor without them: as stop())."""
        if self.seconds is None:
            return self.stop()
        self._proc.wait(self.seconds + timeout)
        return self._report()

    def stop(self) -> dict:
        """End the loop now; the report of what it saw."""
        if self._proc.poll() is None:
            self._proc.terminate()
        self._proc.wait(30.0)
        return self._report()

    def _report(self) -> dict:
        self._reader.join(10.0)
        head = [x for x in self._lines if "priority" in x]
        if not head:
            raise RuntimeError(f"the stall monitor reported nothing (exit code {self._proc.returncode})")
        gaps = [x for x in self._lines if "ms" in x]
        ms = [g["ms"] for g in gaps]
        return {
            "seconds": time.time() - self._t0 if self.seconds is None else self.seconds,
            "threshold_ms": self.threshold_ms,
            "priority": head[0]["priority"],
            "stalls": len(ms),
            "stall_max_ms": max(ms, default=0.0),
            "stalls_over_20ms": sum(g > 20.0 for g in ms),
            "gaps_ms": ms,
            "gaps_at": [g["at"] for g in gaps],
        }

    def close(self) -> None:
        if self._proc.poll() is None:
            self._proc.kill()
            self._proc.wait()


def within(report: dict, start: float, end: float) -> list[float]:
    """The gaps [ms] of a StallMonitor report that ended in the wall-clock window [start, end]."""
    return [ms for ms, at in zip(report["gaps_ms"], report["gaps_at"]) if start <= at <= end]


def excused_steps(gaps_ms: list[float], dt_ms: float = 20.0) -> int:
    """Steps a paced run may miss because of the machine's stalls: the ones due during each stall
    longer than a step, and the one after it."""
    return sum(math.ceil(g / dt_ms) + 1 for g in gaps_ms if g > dt_ms)
