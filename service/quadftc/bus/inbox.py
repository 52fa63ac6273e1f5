"""A low-latency receive queue with timeouts, on top of a Zenoh FIFO channel.

Why not a callback and a condition variable: a Python callback runs on a helper thread that must
take the GIL and then wake the waiting thread, two thread hand-offs per sample. A thread blocked
in `FifoChannel.recv()` (GIL released) is woken directly by Zenoh's receive task, which takes a
large share off every lock-step round trip (`quadftc bench bus` measures the round trip).

`recv()` has no timeout, and undeclaring a subscriber while another thread sits in `recv()` is
refused ("Already borrowed"). So a deadline is served by a timer thread (`Waker`) that puts a
session-local wake-up sample (Locality.SESSION_LOCAL, never sent on the network) on the inbox's
own key expression; the receiver sees it, re-checks its deadline and its interrupt flag, and goes
back to waiting if neither applies. A wake-up is marked by its attachment; a stray or forged one
is harmless by construction (the receiver only re-checks).
"""

from __future__ import annotations

import math
import threading
import time

import zenoh

_WAKE = b"quadftc-wake"


class Waker:
    """One timer thread serving the deadlines of several inboxes.

    Setting a deadline later than the one the thread already sleeps towards costs nothing (no
    notification), so a lock-step loop that re-arms a 1 s timeout every 100 us wakes the thread
    about once per second, not per step.
    """

    def __init__(self, name: str = "quadftc-waker"):
        self._cond = threading.Condition()
        self._inboxes: list[Inbox] = []
        self._sleep_until = math.inf
        self._stopped = False
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def _register(self, inbox: Inbox) -> None:
        with self._cond:
            self._inboxes.append(inbox)

    def _unregister(self, inbox: Inbox) -> None:
        with self._cond:
            if inbox in self._inboxes:
                self._inboxes.remove(inbox)

    def _arm(self, inbox: Inbox, deadline: float | None) -> None:
        # under the lock, so that the timer thread's "fired, clear it" cannot erase a newer deadline
        with self._cond:
            inbox._deadline = deadline
            if deadline is not None and deadline < self._sleep_until:
                self._cond.notify()

    def _run(self) -> None:
        with self._cond:
            while not self._stopped:
                now = time.monotonic()
                nearest = math.inf
                for inbox in self._inboxes:
                    deadline = inbox._deadline
                    if deadline is None:
                        continue
                    if deadline <= now:
                        inbox._deadline = None  # fire once per recv()
                        inbox._wake()
                    else:
                        nearest = min(nearest, deadline)
                self._sleep_until = nearest
                self._cond.wait(None if nearest == math.inf else nearest - now)
                self._sleep_until = math.inf

    def close(self) -> None:
        with self._cond:
            self._stopped = True
            self._cond.notify()
        self._thread.join(timeout=2.0)


class Inbox:
    """Samples of one key expression, received in order on the owner's thread.

    recv(deadline) returns the next data sample, or None when the monotonic `deadline` passed or
    interrupt() was called (check `interrupted`). Samples that arrived before the interrupt are
    still delivered first: a plant's last state is followed by its liveliness DELETE, which
    interrupts the receiver, and the state must not be lost to it. Only one thread may call
    recv()/poll().
    """

    def __init__(self, session: zenoh.Session, key_expr: str, waker: Waker, capacity: int = 256):
        self.key_expr = key_expr
        self._waker = waker
        self._sub = session.declare_subscriber(key_expr, zenoh.handlers.FifoChannel(capacity))
        self._local = session.declare_publisher(key_expr, allowed_destination=zenoh.Locality.SESSION_LOCAL)
        self._deadline: float | None = None
        self.interrupted = False
        self._closed = False
        self._lock = threading.Lock()  # a put on a publisher being undeclared is refused ("Already borrowed")
        waker._register(self)

    def _wake(self) -> None:
        with self._lock:
            if self._closed:
                return
            try:
                self._local.put(b"", attachment=_WAKE)
            except zenoh.ZError:  # the session is closing: the receiver is being released anyway
                pass

    def interrupt(self) -> None:
        """Make the current (or next) recv() return None; thread-safe."""
        self.interrupted = True
        self._wake()

    def recv(self, deadline: float | None = None) -> zenoh.Sample | None:
        if self.interrupted:
            return self.poll()
        if deadline is not None:
            if deadline <= time.monotonic():
                return self.poll()
            self._waker._arm(self, deadline)
        try:
            while True:
                try:
                    sample = self._sub.recv()
                except zenoh.ZError:  # channel closed: the session was closed under us
                    self.interrupted = True
                    return None
                attachment = sample.attachment
                if attachment is None or attachment.to_bytes() != _WAKE:
                    return sample
                if self.interrupted:
                    return self.poll()
                if deadline is not None and time.monotonic() >= deadline:
                    return None
        finally:
            if deadline is not None:
                self._waker._arm(self, None)

    def poll(self) -> zenoh.Sample | None:
        """The next data sample if one is already there, else None (never blocks)."""
        while True:
            try:
                sample = self._sub.try_recv()
            except zenoh.ZError:
                return None
            if sample is None or sample.attachment is None or sample.attachment.to_bytes() != _WAKE:
                return sample

    def close(self) -> None:
        """Undeclare; call from the owner thread (or once no recv() is running)."""
        self._waker._unregister(self)
        with self._lock:
            if self._closed:
                return
            self._closed = True
            for entity in (self._sub, self._local):
                try:
                    # zenoh stubs undeclare() unannotated; on the union of the two, the config's exclude misses it
                    entity.undeclare()  # type: ignore[no-untyped-call]
                except zenoh.ZError:
                    pass
