"""Live fan-out of runs' rows, events and status to WebSocket and SSE subscribers.

Publishers are run worker threads; subscribers are coroutines on the server's event loop. Each
subscriber has a bounded queue that drops its oldest message when full, so a slow dashboard loses
samples (and is told how many) but never slows a run down.
"""

from __future__ import annotations

import asyncio
import threading
from collections import defaultdict
from dataclasses import dataclass, field

_CLOSE = object()


class TooManyStreams(RuntimeError):
    """The run has as many live streams open as the service allows one run."""


@dataclass(eq=False)
class Subscription:
    run_id: str
    queue: asyncio.Queue
    every: int = 1  # rows: only those with k % every == 0
    dropped: int = 0
    closed: bool = False

    def offer(self, message) -> None:
        if self.closed:
            return
        if message is not _CLOSE and message.get("type") == "row" and message["row"]["k"] % self.every:
            return
        if self.queue.full():
            self.queue.get_nowait()
            self.dropped += 1
        self.queue.put_nowait(message)
        if message is _CLOSE:
            self.closed = True

    async def next(self) -> dict | None:
        """The next message, None once the stream has ended."""
        message = await self.queue.get()
        return None if message is _CLOSE else message


@dataclass(eq=False)
class StreamHub:
    loop: asyncio.AbstractEventLoop
    maxsize: int = 4096
    max_per_run: int = 16  # streams open on one run: each costs the run's worker a message per row
    _subs: dict[str, set[Subscription]] = field(default_factory=lambda: defaultdict(set))
    _ended: set[str] = field(default_factory=set)
    _lock: threading.Lock = field(default_factory=threading.Lock)
    _closed: bool = False

    # -- event-loop side ----------------------------------------------------------------------

    def subscribe(self, run_id: str, every: int = 1) -> Subscription:
        """A new stream of the run; TooManyStreams when it has max_per_run open already."""
        sub = Subscription(run_id, asyncio.Queue(self.maxsize), every=every)
        with self._lock:
            if self._closed or run_id in self._ended:
                sub.offer(_CLOSE)
            elif len(self._subs.get(run_id, ())) >= self.max_per_run:
                raise TooManyStreams(
                    f"run {run_id} has {self.max_per_run} live streams open, the most the service serves one run "
                    "(settings: max_stream_subscribers); close one or page GET /telemetry instead"
                )
            else:
                self._subs[run_id].add(sub)
        return sub

    def unsubscribe(self, sub: Subscription) -> None:
        with self._lock:
            subs = self._subs.get(sub.run_id)
            if subs is not None:
                subs.discard(sub)
                if not subs:
                    del self._subs[sub.run_id]

    def _fanout(self, run_id: str, message, end: bool) -> None:
        with self._lock:
            subs = list(self._subs.get(run_id, ()))
            if end:
                self._subs.pop(run_id, None)
        for sub in subs:
            sub.offer(message)
            if end:
                sub.offer(_CLOSE)

    def close(self) -> None:
        """End every stream (at shutdown, before the server waits for open connections)."""
        with self._lock:
            self._closed = True
            subs = [s for group in self._subs.values() for s in group]
            self._subs.clear()
        for sub in subs:
            sub.offer(_CLOSE)

    # -- any thread ---------------------------------------------------------------------------

    def wants(self, run_id: str) -> bool:
        """Whether anyone listens to `run_id` (so a publisher can skip building messages)."""
        return run_id in self._subs

    def publish(self, run_id: str, message: dict, end: bool = False) -> None:
        """Send `message` to the run's subscribers; with end=True, then end their streams."""
        if end:
            with self._lock:
                self._ended.add(run_id)
        if self._closed or self.loop.is_closed():
            return
        if not end and not self.wants(run_id):
            return
        try:
            self.loop.call_soon_threadsafe(self._fanout, run_id, message, end)
        except RuntimeError:  # the loop closed between the check and the call: nobody is listening
            pass
