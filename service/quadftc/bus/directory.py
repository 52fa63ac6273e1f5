"""The service's embedded Zenoh peer and the remote plant nodes it can see.

Plant nodes (`quadftc plant`) hold the liveliness token quadftc/@v1/plants/<name> while they
serve; the directory follows those tokens (with history, so nodes that came up before the
service count) and lends its session to the runs that fly a remote plant. A node reaches the
service by connecting to its listen endpoint, or the service reaches a node through
`connect` endpoints.

Only plants that authenticate join (`service_bus`): the session accepts the users of one
credentials file (made, 0600, on first start; a line per plant that has a user of its own), its
access control lets them put nothing but what a plant puts, and a plant's own user only on that
plant's runs (quadftc.bus.security.service_acl); it listens on the network only with TLS. A port
it cannot listen on is an error (BusUnavailable) with a hint, never a quiet move to another port
that remote plants do not know; port 0 asks for a free one, and `endpoints` says which it got (the service prints it).
"""

from __future__ import annotations

import logging
import socket
import threading
from collections.abc import Iterable
from dataclasses import replace
from pathlib import Path

import zenoh

from quadftc.bus import keys
from quadftc.bus.codec import CodecError, decode_plant_info
from quadftc.bus.messages import PlantInfo
from quadftc.bus.security import (
    SHARED_USER,
    BusAuth,
    Credentials,
    TlsFiles,
    endpoint_host,
    ensure_credentials,
    issue_plant_credentials,
    network_listen_problem,
    self_signed,
    service_acl,
)
from quadftc.bus.session import BusConfig, free_tcp_port, open_session

log = logging.getLogger(__name__)

PLANT_USER = SHARED_USER  # the user of a credentials file the service makes
_PORT_TRIES = 3  # port 0: free ports tried in turn (another process may take one first)


class BusUnavailable(RuntimeError):
    """The service's Zenoh session cannot be set up as configured (the message says why, and what to do)."""


def service_bus(
    listen: Iterable[str],
    connect: Iterable[str],
    folder: Path,
    credentials: Path | None = None,
    tls_certificate: Path | None = None,
    tls_key: Path | None = None,
    tls_ca: Path | None = None,
    plants: Iterable[str] = (),
) -> tuple[BusConfig, Path]:
    """The service's session config and the credentials file its plants present.

    `folder` holds what the service makes itself (0700): `credentials` unless one is given, and
    for tls/ endpoints a certificate, its key and the ca.pem remote plants trust, unless given.
    Each of `plants` gets a user of its own in the credentials file and a file with that pair
    alone (plants/<name> beside it), so that plant's node is confined to its own runs."""
    listen, connect = tuple(listen), tuple(connect)
    for ep in listen:
        problem = network_listen_problem(ep)
        if problem is not None:
            raise BusUnavailable(problem)
    cred_file = (credentials or folder / "credentials").resolve()
    try:
        creds = ensure_credentials(cred_file, PLANT_USER)
        for name in plants:
            issue_plant_credentials(cred_file, name)
        users = [c.user for c in Credentials.read_all(cred_file)]
    except (OSError, ValueError) as exc:
        raise BusUnavailable(str(exc)) from None
    tls = None
    if any(ep.startswith("tls/") for ep in listen + connect):
        made = self_signed(folder / "tls", [endpoint_host(ep)[1] for ep in listen])
        tls = TlsFiles(ca=tls_ca or made.ca, certificate=tls_certificate or made.certificate, key=tls_key or made.key)
    cfg = BusConfig(
        listen=listen,
        connect=connect,
        auth=BusAuth(credentials=creds, dictionary=cred_file),
        tls=tls,
        access_control=service_acl(users),
    )
    return cfg, cred_file


def taken_port_problem(endpoints: Iterable[str]) -> str | None:
    """Why listening on one of `endpoints` (tcp/tls, a port given) would fail now, or None: a
    check before the service starts, so a taken port is one line, not a failed start-up."""
    for ep in endpoints:
        proto, host, port = endpoint_host(ep)
        if proto not in ("tcp", "tls") or port in ("", "0"):
            continue
        family = socket.AF_INET6 if ":" in host else socket.AF_INET
        with socket.socket(family, socket.SOCK_STREAM) as probe:
            probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as Zenoh binds: TIME_WAIT is no conflict
            try:
                probe.bind((host.strip("[]"), int(port)))
            except OSError as exc:
                return _why(exc, (ep,))
    return None


def _with_ports(endpoints: tuple[str, ...]) -> tuple[str, ...]:
    """tcp/tls endpoints on port 0 with a free port chosen here, so the port in use is known."""
    out = []
    for ep in endpoints:
        proto, host, port = endpoint_host(ep)
        if proto in ("tcp", "tls") and port == "0":
            ep = f"{proto}/{host}:{free_tcp_port(host.strip('[]'))}"
        out.append(ep)
    return tuple(out)


def _why(exc: Exception, endpoints: tuple[str, ...]) -> str:
    text = str(exc)
    where = ", ".join(endpoints)
    if "Address already in use" in text:
        return (
            f"cannot listen on {where}: the port is taken (another quadftc serve, or a zenohd?). "
            "Stop it, or choose another endpoint (--zenoh-listen, QUADFTC_ZENOH_LISTEN; port 0 picks a free "
            "one, printed at start-up); remote plants connect to the endpoint the service prints."
        )
    first = text.split(" at ", 1)[0]  # Zenoh appends the source location of its error
    return f"cannot open the Zenoh session on {where}: {first}"


REMOTE_PREFIX = "remote:"  # plant ids of remote nodes in the service's plant list


def remote_plant_id(name: str) -> str:
    return f"{REMOTE_PREFIX}{name}"


INFO_TIMEOUT_S = 2.0  # a node answers its info query at once; one that does not in this time says nothing


def _decoded(reply: zenoh.Reply) -> PlantInfo | None:
    if reply.ok is None:
        return None
    try:
        return decode_plant_info(reply.ok.payload.to_bytes())
    except CodecError as exc:
        log.warning("a plant node's info was refused: %s", exc)
        return None


def ask_plant_info(session: zenoh.Session, name: str, timeout: float = INFO_TIMEOUT_S) -> PlantInfo | None:
    """What plant node `name` says of its plant; None if it does not answer."""
    for reply in session.get(keys.plant_info(name), timeout=timeout):
        info = _decoded(reply)
        if info is not None and info.plant == name:
            return info
    return None


def _public(info: PlantInfo | None) -> dict[str, object]:
    """A node's info as the plant list shows an upload's."""
    if info is None:
        return {}
    return {
        "vehicle": info.vehicle.model_dump(mode="json"),
        "missing_inputs": list(info.missing_inputs),
        "missing_initial": list(info.missing_initial),
    }


class PlantDirectory:
    def __init__(self, cfg: BusConfig, credentials_file: Path | None = None):
        self.cfg = cfg
        self.credentials_file = credentials_file  # what a plant presents (--credentials), if any
        self.session: zenoh.Session | None = None
        self._names: set[str] = set()
        self._info: dict[str, PlantInfo] = {}  # what each node said of its plant (asked when its token came)
        self._lock = threading.Lock()
        self._sub: zenoh.Subscriber[None] | None = None

    @property
    def endpoints(self) -> tuple[str, ...]:
        """Where it listens (after start: with the ports it got)."""
        return self.cfg.listen

    @property
    def own_users(self) -> list[str]:
        """The plants that have a bus user of their own in the credentials file."""
        if self.credentials_file is None:
            return []
        return [c.user for c in Credentials.read_all(self.credentials_file) if c.user != SHARED_USER]

    def start(self) -> None:
        """Open the session; BusUnavailable (one line, with a hint) when it cannot listen as configured."""
        session, self.cfg = self._open()
        self.session = session
        log.info("zenoh: listening on %s", ", ".join(self.cfg.listen) or "(no endpoint)")
        self._sub = session.liveliness().declare_subscriber(keys.ALL_PLANTS, self._on_token, history=True)

    def _open(self) -> tuple[zenoh.Session, BusConfig]:
        """The session and the config it opened with (port 0 replaced by the port it got). Only a
        port chosen here that someone took in the meantime is tried again, with another."""
        for _ in range(_PORT_TRIES - 1):
            cfg = replace(self.cfg, listen=_with_ports(self.cfg.listen))
            try:
                return open_session(cfg), cfg
            except Exception as exc:  # Zenoh raises one error type for every cause: read its words
                if cfg.listen == self.cfg.listen or "Address already in use" not in str(exc):
                    raise BusUnavailable(_why(exc, cfg.listen)) from None
        cfg = replace(self.cfg, listen=_with_ports(self.cfg.listen))
        try:
            return open_session(cfg), cfg
        except Exception as exc:
            raise BusUnavailable(_why(exc, cfg.listen)) from None

    def _on_token(self, sample: zenoh.Sample) -> None:
        name = str(sample.key_expr).rsplit("/", 1)[-1]
        with self._lock:
            self._info.pop(name, None)  # a node that comes back may serve another plant
            if sample.kind == zenoh.SampleKind.PUT:
                self._names.add(name)
            else:
                self._names.discard(name)
        if sample.kind == zenoh.SampleKind.PUT and self.session is not None:
            self.session.get(keys.plant_info(name), self._on_info, timeout=INFO_TIMEOUT_S)

    def _on_info(self, reply: zenoh.Reply) -> None:
        info = _decoded(reply)
        if info is not None:
            with self._lock:
                if info.plant in self._names:
                    self._info[info.plant] = info

    def info(self, name: str) -> PlantInfo | None:
        """What node `name` says of its plant: asked again if its answer has not come yet; None
        from a node that does not say (the run then models Table 1, as it always did)."""
        with self._lock:
            known = self._info.get(name)
        if known is not None or self.session is None:
            return known
        info = ask_plant_info(self.session, name)
        if info is None:
            log.warning("plant node %r says nothing of its plant: its runs model Table 1", name)
            return None
        with self._lock:
            self._info[name] = info
        return info

    def plants(self) -> list[dict[str, object]]:
        with self._lock:
            names = sorted(self._names)
            info = {n: self._info.get(n) for n in names}
        return [
            {
                "id": remote_plant_id(n),
                "name": n,
                "kind": "remote",
                "mapping": None,
                "info": _public(info[n]),
                "created_at": None,
            }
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
