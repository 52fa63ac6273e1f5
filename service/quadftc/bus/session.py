"""Opening Zenoh sessions the quadftc way, and measuring them.

Embedded default: one peer session per participant on loopback with explicit TCP endpoints and
multicast scouting off, so nothing outside the machine is touched and no router is needed: one
participant listens on `tcp/127.0.0.1:<port>`, the others connect to it (`loopback_peer`).
Peers do not forward for each other; two participants that both only connect to a third would
not hear each other. So every loopback peer also listens on `tcp/127.0.0.1:0` (an OS-chosen port)
and Zenoh's gossip (over the links that exist, no multicast) completes the mesh. Distributed: any
endpoint lists, or a router (`quadftc router`, or a stock zenohd) that every participant connects
to in client or peer mode.

Low-latency transport (`transport/unicast/lowlatency`, which needs QoS off) is on by default: a
lock-step exchanges one small sample at a time, so the per-message overhead it removes is most of
the round trip (`quadftc bench bus` measures it). A peer that does not enable it still connects:
the link falls back to the common setting.
"""

from __future__ import annotations

import json
import signal
import socket
import statistics
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal, cast

import zenoh

from quadftc.bus.security import BusAuth, TlsFiles

DEFAULT_ROUTER_ENDPOINT = "tcp/127.0.0.1:7447"  # zenohd's usual port
DEFAULT_PLANT_ENDPOINT = "tcp/127.0.0.1:7448"  # `quadftc plant` listens here unless told otherwise


@dataclass(frozen=True)
class BusConfig:
    """How one participant joins the bus. Endpoints are Zenoh locators, e.g. "tcp/127.0.0.1:7448"."""

    mode: Literal["peer", "client", "router"] = "peer"
    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    multicast_scouting: bool = False
    low_latency: bool = True
    auth: BusAuth | None = None  # user/password: what it presents, whom its listeners accept
    tls: TlsFiles | None = None  # for tls/... endpoints
    access_control: str | None = None  # Zenoh access_control as JSON (quadftc.bus.security.plant_acl)

    def __post_init__(self) -> None:
        if self.mode not in ("peer", "client", "router"):
            raise ValueError(f"mode must be peer, client or router, got {self.mode!r}")
        object.__setattr__(self, "listen", tuple(self.listen))
        object.__setattr__(self, "connect", tuple(self.connect))
        for ep in self.listen + self.connect:
            if not isinstance(ep, str) or "/" not in ep:
                raise ValueError(f"not a Zenoh endpoint (e.g. tcp/127.0.0.1:7447): {ep!r}")
        if self.mode == "client" and not self.connect and not self.multicast_scouting:
            raise ValueError("a client needs a connect endpoint (or multicast scouting) to find a router")

    def to_zenoh(self) -> zenoh.Config:
        conf = zenoh.Config()
        conf.insert_json5("mode", json.dumps(self.mode))
        conf.insert_json5("listen/endpoints", json.dumps(list(self.listen)))
        conf.insert_json5("connect/endpoints", json.dumps(list(self.connect)))
        conf.insert_json5("scouting/multicast/enabled", json.dumps(self.multicast_scouting))
        if self.low_latency:
            conf.insert_json5("transport/unicast/lowlatency", "true")
            conf.insert_json5("transport/unicast/qos/enabled", "false")
        for path, value in self._security_items().items():
            conf.insert_json5(path, json.dumps(value))
        if self.access_control is not None:
            conf.insert_json5("access_control", self.access_control)
        return conf

    def _security_items(self) -> dict[str, object]:
        items = self.auth.zenoh_items() if self.auth is not None else {}
        return items | (self.tls.zenoh_items() if self.tls is not None else {})


def block_termination_signals() -> Callable[[], int]:
    """Block SIGINT and SIGTERM in this thread and in every thread started afterwards (call it
    before opening sessions, whose runtime threads inherit the mask); returns a function that
    waits for one of them and returns its number. No Python signal handler runs, so nothing can
    interrupt a thread that holds a lock."""
    sigs = {signal.SIGINT, signal.SIGTERM}
    signal.pthread_sigmask(signal.SIG_BLOCK, sigs)
    return lambda: signal.sigwait(sigs)


def open_session(cfg: BusConfig) -> zenoh.Session:
    """A Zenoh session for `cfg` (close it, or use it as a context manager)."""
    return zenoh.open(cfg.to_zenoh())


def free_tcp_port(host: str = "127.0.0.1") -> int:
    """A TCP port that was free a moment ago (the OS picks it; a tiny race remains, as always)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        port: int = s.getsockname()[1]
        return port


def loopback_endpoint(port: int | None = None) -> str:
    return f"tcp/127.0.0.1:{free_tcp_port() if port is None else port}"


LOOPBACK_ANY_PORT = "tcp/127.0.0.1:0"


def loopback_peer(connect: str, auth: BusAuth | None = None) -> BusConfig:
    """A loopback peer that connects to `connect` and is itself reachable (for the mesh), with
    `auth` on both: what it presents, and whom its own listener accepts."""
    return BusConfig(listen=(LOOPBACK_ANY_PORT,), connect=(connect,), auth=auth)


def wait_matching(publisher: zenoh.Publisher, timeout: float) -> bool:
    """Block until `publisher` has a matching subscriber (event-driven, no polling); False on timeout."""
    event = threading.Event()

    def on_status(status: zenoh.MatchingStatus) -> None:
        if status.matching:
            event.set()

    listener = publisher.declare_matching_listener(on_status)
    try:
        if has_subscriber(publisher):
            return True
        return event.wait(timeout)
    finally:
        listener.undeclare()


def has_subscriber(publisher: zenoh.Publisher) -> bool:
    """Whether `publisher` has a matching subscriber now."""
    # zenoh's stub types matching_status as a bool; it is a MatchingStatus, whose .matching is
    status = cast(zenoh.MatchingStatus, publisher.matching_status)
    return status.matching


def summarize_us(samples: list[float]) -> dict[str, float]:
    """count, mean, median, p99, min and max of a list of microsecond samples."""
    if not samples:
        return {"n": 0}
    xs = sorted(samples)
    return {
        "n": len(xs),
        "mean_us": statistics.fmean(xs),
        "median_us": statistics.median(xs),
        "p99_us": xs[min(len(xs) - 1, int(0.99 * len(xs)))],
        "min_us": xs[0],
        "max_us": xs[-1],
    }


def measure_rtt_us(
    n: int = 1000, warmup: int = 100, payload_size: int = 224, low_latency: bool = True, timeout: float = 5.0
) -> list[float]:
    """Ping/pong round trips [us] between two peer sessions of this process over TCP loopback.

    The echo side runs in a thread blocked on a FIFO channel; the pinger waits on its own FIFO.
    This is the transport alone (no codec, no plant, no controller); `quadftc bench bus` measures
    the whole two-process lock-step.
    """
    ep = loopback_endpoint()
    a_cfg = BusConfig(listen=(ep,), low_latency=low_latency)
    b_cfg = BusConfig(connect=(ep,), low_latency=low_latency)
    payload = bytes(payload_size)
    with open_session(a_cfg) as a, open_session(b_cfg) as b:
        pong_pub = b.declare_publisher("quadftc/@v1/_rtt/pong", express=True)
        ping_sub = b.declare_subscriber("quadftc/@v1/_rtt/ping", zenoh.handlers.FifoChannel(16))
        ping_pub = a.declare_publisher("quadftc/@v1/_rtt/ping", express=True)
        pong_sub = a.declare_subscriber("quadftc/@v1/_rtt/pong", zenoh.handlers.FifoChannel(16))
        if not (wait_matching(ping_pub, timeout) and wait_matching(pong_pub, timeout)):
            raise TimeoutError(f"RTT sessions did not match within {timeout} s on {ep}")
        total = n + warmup

        def echo() -> None:
            for _ in range(total):
                pong_pub.put(ping_sub.recv().payload)

        thread = threading.Thread(target=echo, name="quadftc-rtt-echo", daemon=True)
        thread.start()
        samples: list[float] = []
        for _ in range(total):
            t0 = time.perf_counter_ns()
            ping_pub.put(payload)
            pong_sub.recv()
            samples.append((time.perf_counter_ns() - t0) / 1000.0)
        thread.join(timeout)
    return samples[warmup:]


def zenoh_rtt_median_us(n: int = 1000) -> float:
    """The median of measure_rtt_us (for `quadftc bench cosim`)."""
    return statistics.median(measure_rtt_us(n))
