"""The service's embedded Zenoh peer and the remote plant nodes it can see.

Plant nodes (`quadftc plant`) hold the liveliness token quadftc/@v1/plants/<name> while they
serve; the directory follows those tokens (with history, so nodes that came up before the
service count) and lends its session to the runs that fly a remote plant. A node reaches the
service by connecting to its listen endpoint, or the service reaches a node through
`connect` endpoints.
"""

from __future__ import annotations

import logging
import threading

import zenoh

from quadftc.bus import keys
from quadftc.bus.session import BusConfig, open_session

log = logging.getLogger(__name__)

REMOTE_PREFIX = "remote:"  # plant ids of remote nodes in the service's plant list


def remote_plant_id(name: str) -> str:
    return f"{REMOTE_PREFIX}{name}"


class PlantDirectory:
    def __init__(self, cfg: BusConfig):
        self.cfg = cfg
        self.session: zenoh.Session | None = None
        self._names: set[str] = set()
        self._lock = threading.Lock()
        self._sub: zenoh.Subscriber[None] | None = None

    def start(self) -> None:
        try:
            self.session = open_session(self.cfg)
        except Exception as exc:  # e.g. the port is taken by another service: fall back, say so
            fallback = BusConfig(listen=("tcp/127.0.0.1:0",), connect=self.cfg.connect)
            log.warning(
                "zenoh: cannot listen on %s (%s); listening on a free loopback port instead",
                ", ".join(self.cfg.listen),
                exc,
            )
            self.session = open_session(fallback)
        self._sub = self.session.liveliness().declare_subscriber(keys.ALL_PLANTS, self._on_token, history=True)

    def _on_token(self, sample: zenoh.Sample) -> None:
        name = str(sample.key_expr).rsplit("/", 1)[-1]
        with self._lock:
            if sample.kind == zenoh.SampleKind.PUT:
                self._names.add(name)
            else:
                self._names.discard(name)

    def plants(self) -> list[dict[str, object]]:
        with self._lock:
            names = sorted(self._names)
        return [
            {"id": remote_plant_id(n), "name": n, "kind": "remote", "mapping": None, "info": {}, "created_at": None}
            for n in names
        ]

    def has(self, name: str) -> bool:
        with self._lock:
            return name in self._names

    def stop(self) -> None:
        if self._sub is not None:
            self._sub.undeclare()
            self._sub = None
        if self.session is not None:
            self.session.close()
            self.session = None
