"""Zenoh's own security, the quadftc way: user/password authentication, access control, TLS files.

Authentication (Zenoh's `transport/auth/usrpwd`): a session that listens with a dictionary file
accepts only sessions that present one of its `user:password` lines; a session that connects
presents its credentials. A credentials file is such a dictionary with one line, so the same file
serves both ends: the listening side reads it as its dictionary, the connecting side as the pair it
presents. Files holding a password are written 0600 in a folder only their owner can open.

Access control (Zenoh's `access_control`): on the session that has it, messages from other
sessions are allowed only where a rule lets the username they authenticated with through;
everything else is denied. `plant_acl` lets a plant's user put only what a plant puts (state,
status, events of a run), announce its name and answer run requests: it can never forge a fault,
a command or another participant's estimates. `service_acl` (the service's session) confines a
user named for a plant (`issue_plant_credentials`) to that plant's runs, whose ids carry its
name; `listening_plant_acl` (a plant that listens) takes runs and commands only from the service's
user. The session's own publications are not filtered.

TLS (`tls/host:port` endpoints): the listening side holds a certificate and its key, the
connecting side the certificate it trusts (`root_ca_certificate`); `self_signed` makes them.
Listening beyond loopback without TLS is refused where quadftc listens (`network_listen_problem`).
"""

from __future__ import annotations

import datetime
import ipaddress
import json
import os
import secrets
import socket
import tempfile
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from quadftc.bus import keys

_PRIVATE_FILE = 0o600
_PRIVATE_DIR = 0o700
SHARED_USER = "plant"  # the user of a credentials file any plant may present (not one plant's own)


@dataclass(frozen=True)
class Credentials:
    """A Zenoh user and password (the password never shows in a repr)."""

    user: str
    password: str = field(repr=False)

    def __post_init__(self) -> None:
        for what, value in (("user", self.user), ("password", self.password)):
            if not value or ":" in value or any(c.isspace() for c in value):
                raise ValueError(f"a bus {what} must be non-empty, without ':' or white space")

    @classmethod
    def generate(cls, user: str) -> Credentials:
        return cls(user, secrets.token_urlsafe(32))

    @classmethod
    def read(cls, path: str | Path) -> Credentials:
        """The first `user:password` line of a credentials file."""
        return cls.read_all(path)[0]

    @classmethod
    def read_all(cls, path: str | Path) -> list[Credentials]:
        """Every `user:password` line of a credentials file (a Zenoh dictionary), at least one."""
        p = Path(path)
        try:
            text = p.read_text(encoding="utf-8")
        except OSError as exc:
            raise ValueError(f"cannot read the bus credentials file {p}: {exc.strerror}") from None
        pairs = []
        for line in text.splitlines():
            if line.strip():
                user, sep, password = line.strip().partition(":")
                if not sep:
                    raise ValueError(f"{p} is not a bus credentials file (lines user:password)")
                pairs.append(cls(user, password))
        if not pairs:
            raise ValueError(f"the bus credentials file {p} is empty")
        return pairs

    def line(self) -> str:
        return f"{self.user}:{self.password}\n"

    def write(self, path: str | Path) -> Path:
        """Write this pair as a credentials file, 0600 (created so, never widened for a moment)."""
        return write_private(Path(path), self.line())


def write_private(path: Path, text: str) -> Path:
    """`text` into `path`, readable and writable by its owner only; its folder is made 0700."""
    path.parent.mkdir(parents=True, exist_ok=True, mode=_PRIVATE_DIR)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, _PRIVATE_FILE)
    try:
        os.fchmod(fd, _PRIVATE_FILE)  # an existing file keeps its mode under O_CREAT: narrow it
        os.write(fd, text.encode("utf-8"))
    finally:
        os.close(fd)
    return path


def ensure_credentials(path: str | Path, user: str) -> Credentials:
    """The credentials in `path`, made (random password, 0600) when the file does not exist yet."""
    p = Path(path)
    if p.exists():
        return Credentials.read(p)
    made = Credentials.generate(user)
    made.write(p)
    return made


def plant_credentials_file(dictionary: Path, plant: str) -> Path:
    """Where the credentials file of plant `plant` lives next to the service's `dictionary`."""
    return dictionary.parent / "plants" / keys.check_chunk(plant, "plant name")


def issue_plant_credentials(dictionary: str | Path, plant: str) -> Path:
    """A user of its own for plant `plant`: a line `plant:<random password>` in the service's
    `dictionary` (made with the shared user's line first when it does not exist yet), and that
    one line in its own file (plant_credentials_file, 0600), the one to hand to that plant's
    `quadftc plant --credentials`. Kept as they are when both exist already."""
    d = Path(dictionary)
    ensure_credentials(d, SHARED_USER)
    own = plant_credentials_file(d, plant)
    pairs = {c.user: c for c in Credentials.read_all(d)}
    if plant not in pairs:
        pairs[plant] = Credentials.read(own) if own.exists() else Credentials.generate(plant)
        write_private(d, "".join(c.line() for c in pairs.values()))
    if not own.exists() or Credentials.read(own) != pairs[plant]:
        pairs[plant].write(own)
    return own


@dataclass(frozen=True)
class BusAuth:
    """What a session presents when it connects (`credentials`) and whom its listeners accept
    (`dictionary`: a file of user:password lines; None: whoever connects, Zenoh's default)."""

    credentials: Credentials | None = None
    dictionary: Path | None = None

    @classmethod
    def from_file(cls, path: str | Path) -> BusAuth:
        """Both ends from one credentials file: present its pair, accept only its pair."""
        p = Path(path).resolve()
        return cls(credentials=Credentials.read(p), dictionary=p)

    def zenoh_items(self) -> dict[str, object]:
        items: dict[str, object] = {}
        if self.credentials is not None:
            items["transport/auth/usrpwd/user"] = self.credentials.user
            items["transport/auth/usrpwd/password"] = self.credentials.password
        if self.dictionary is not None:
            items["transport/auth/usrpwd/dictionary_file"] = str(self.dictionary)
        return items


@dataclass(frozen=True)
class TlsFiles:
    """PEM files for `tls/...` endpoints: `ca` is the certificate a connecting side trusts;
    `certificate` and `key` are what a listening side presents."""

    ca: Path | None = None
    certificate: Path | None = None
    key: Path | None = None

    def __post_init__(self) -> None:
        if (self.certificate is None) != (self.key is None):
            raise ValueError("a TLS listener needs both a certificate and its private key")

    def zenoh_items(self) -> dict[str, object]:
        items: dict[str, object] = {}
        if self.ca is not None:
            items["transport/link/tls/root_ca_certificate"] = str(self.ca)
        if self.certificate is not None and self.key is not None:
            items["transport/link/tls/listen_certificate"] = str(self.certificate)
            items["transport/link/tls/listen_private_key"] = str(self.key)
        return items


# -- access control ------------------------------------------------------------------------------

# What a plant puts on its run's keys; everything else of a run (commands, outer samples,
# estimates, faults) comes from the controller's side alone.
_PLANT_PUTS = ("plant/state", "status", "events")
_PLANT_READS = ("ctrl/cmd", "ctrl/outer", "fault", "est", "plant/state", "status", "events")
_CONTROLLER_PUTS = ("ctrl/cmd", "ctrl/outer", "fault", "est")
_ALL_MESSAGES = [
    "put",
    "delete",
    "declare_subscriber",
    "query",
    "reply",
    "declare_queryable",
    "liveliness_token",
    "liveliness_query",
    "declare_liveliness_subscriber",
]
_FOLLOW_PLANTS = ["declare_liveliness_subscriber", "liveliness_query"]


def plant_acl(users: Iterable[str], run_id: str = "*", plant: str = "*") -> str:
    """Zenoh `access_control` (JSON) for a session that plants connect to with `users`.

    From those users it lets through only: puts of plant/state, status and events of run `run_id`,
    subscriptions to that run's keys, the liveliness token and the start and info queryables of
    plant `plant`, and the replies to run requests and info queries ("*": any one run id or plant
    name). Every other message from them, and every message of an unlisted user, is denied.
    Towards them it sends anything under quadftc/@v1 (commands, faults, run requests, its
    subscriptions)."""
    egress = [_rule("out", _ALL_MESSAGES, "egress", [f"{keys.PREFIX}/**"])]
    return _acl({"plants": (sorted(set(users)), _plant_rules(run_id, plant) + egress)})


def service_acl(users: Iterable[str]) -> str:
    """Zenoh `access_control` (JSON) of the service's own session, which remote plants join.

    A user named for a plant (any user but SHARED_USER) may announce and serve only that plant
    and put and read only on that plant's runs (`<plant>@...`, keys.plant_run_id); nothing of
    another plant's runs is sent to it. SHARED_USER may serve any other plant name, as one
    credentials file for every plant always could, but never a plant that has a user of its own,
    nor anything of that plant's runs. The rules are fixed when the session opens, before any run
    exists: the plant's name in a run's id is what lets a rule name the runs."""
    everyone = sorted(set(users))
    named = [u for u in everyone if u != SHARED_USER]
    for u in named:
        keys.check_chunk(u, "a plant's bus user")
    policies: dict[str, tuple[list[str], list[dict[str, object]]]] = {}
    if SHARED_USER in everyone:
        owned = [k for u in named for k in _owned_keys(u)]
        rules = _plant_rules("*", "*") + [_rule("out", _ALL_MESSAGES, "egress", [f"{keys.PREFIX}/**"])]
        if owned:
            rules += [_rule(f"not-{flow}", _ALL_MESSAGES, flow, owned, "deny") for flow in ("ingress", "egress")]
        policies["shared"] = ([SHARED_USER], rules)
    for u in named:
        egress = [
            _rule("out", _ALL_MESSAGES, "egress", _owned_keys(u)),
            _rule("follow", _FOLLOW_PLANTS, "egress", [keys.ALL_PLANTS]),
        ]
        policies[f"plant-{u}"] = ([u], _plant_rules(keys.plant_runs(u), u) + egress)
    return _acl(policies)


def listening_plant_acl(service_user: str, plant: str) -> str:
    """Zenoh `access_control` (JSON) of a plant node that listens itself (`quadftc plant
    --listen`): only `service_user` (the first user of its credentials file, the one a service
    presents) may request runs of plant `plant`, put commands, outer samples, estimates and faults
    on any run, and subscribe to the runs' keys; every other user that authenticates (another
    plant's, say) gets nothing through and is sent nothing."""
    run = f"{keys.PREFIX}/*"
    node = keys.plant_token(plant)
    rules = [
        _rule("controller-puts", ["put"], "ingress", [f"{run}/{k}" for k in _CONTROLLER_PUTS]),
        _rule("controller-reads", ["declare_subscriber"], "ingress", [f"{run}/{k}" for k in _PLANT_READS]),
        _rule("requests", ["query"], "ingress", [f"{node}/start", f"{node}/info"]),
        _rule("follows", _FOLLOW_PLANTS, "ingress", [keys.ALL_PLANTS, node]),
        _rule("out", _ALL_MESSAGES, "egress", [f"{keys.PREFIX}/**"]),
    ]
    return _acl({"service": ([service_user], rules)})


def _plant_rules(run_id: str, plant: str) -> list[dict[str, object]]:
    """What a plant's user may send: its puts and subscriptions on run `run_id`, its token and
    start and info queryables as plant `plant`, the replies to run requests and info queries."""
    run = f"{keys.PREFIX}/{run_id}"
    node = f"{keys.PLANTS}/{plant}"
    return [
        _rule("plant-puts", ["put"], "ingress", [f"{run}/{k}" for k in _PLANT_PUTS]),
        _rule("plant-reads", ["declare_subscriber"], "ingress", [f"{run}/{k}" for k in _PLANT_READS]),
        _rule("plant-announces", ["liveliness_token"], "ingress", [node]),
        _rule("plant-serves", ["declare_queryable", "reply"], "ingress", [f"{node}/start", f"{node}/info"]),
    ]


def _owned_keys(plant: str) -> list[str]:
    """Every key of plant `plant`: its runs, its token and its queryables."""
    return [f"{keys.PREFIX}/{keys.plant_runs(plant)}/**", keys.plant_token(plant), f"{keys.plant_token(plant)}/**"]


def _acl(policies: dict[str, tuple[list[str], list[dict[str, object]]]]) -> str:
    """One subject and policy per entry (id -> its usernames and rules; rule ids made unique by
    the subject's id); default deny."""
    rules, subjects, bound = [], [], []
    for sid, (users, own) in policies.items():
        named = [{**r, "id": f"{sid}/{r['id']}"} for r in own]
        rules += named
        subjects.append({"id": sid, "usernames": users})
        bound.append({"rules": [r["id"] for r in named], "subjects": [sid]})
    return json.dumps(
        {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects, "policies": bound}
    )


def _rule(
    rid: str, messages: list[str], flow: str, key_exprs: list[str], permission: str = "allow"
) -> dict[str, object]:
    return {"id": rid, "messages": messages, "flows": [flow], "permission": permission, "key_exprs": key_exprs}


# -- one run's secrets -----------------------------------------------------------------------------


@dataclass(frozen=True)
class RunSecrets:
    """Fresh credentials of one embedded run: its plant's pair and the dictionary that accepts it."""

    plant: Credentials
    dictionary: Path

    def listener(self) -> BusAuth:
        """The controller's side: accepts the plant, presents nothing (it only listens)."""
        return BusAuth(dictionary=self.dictionary)

    def plant_side(self) -> BusAuth:
        """The plant's side: presents its pair; its own listener (for the mesh) accepts only it."""
        return BusAuth(credentials=self.plant, dictionary=self.dictionary)


@contextmanager
def run_secrets(user: str = "plant") -> Iterator[RunSecrets]:
    """A new random password for `user`, in a dictionary file (0600, in a 0700 folder of its own)
    that exists while the body runs: Zenoh reads it when a session opens."""
    creds = Credentials.generate(user)
    folder = Path(tempfile.mkdtemp(prefix="quadftc-bus-"))  # mkdtemp makes it 0700
    try:
        yield RunSecrets(creds, write_private(folder / "users", creds.line()))
    finally:
        for p in folder.iterdir():
            p.unlink()
        folder.rmdir()


# -- certificates ------------------------------------------------------------------------------------


def self_signed(folder: str | Path, hosts: Iterable[str] = (), days: int = 825) -> TlsFiles:
    """A certificate and its key in `folder` (cert.pem, key.pem 0600), signed by a certificate
    authority made for it (ca.pem; its key is thrown away once it has signed), valid for `hosts`
    plus localhost, 127.0.0.1 and this machine's names. Reused while it is valid for all of
    them; made anew otherwise (then the other side needs the new ca.pem). A remote side trusts it
    by taking ca.pem as its root (`TlsFiles(ca=...)`)."""
    d = Path(folder)
    ca, cert, key = d / "ca.pem", d / "cert.pem", d / "key.pem"
    names = _names(hosts)
    if not (ca.exists() and cert.exists() and key.exists() and _covers(cert, names)):
        pem_ca, pem_cert, pem_key = _make_certificates(names, days)
        write_private(key, pem_key)
        for path, pem in ((ca, pem_ca), (cert, pem_cert)):
            write_private(path, pem)
            path.chmod(0o644)  # certificates are public: they are what the other side needs
    return TlsFiles(ca=ca, certificate=cert, key=key)


def _covers(cert_file: Path, names: list[str]) -> bool:
    """Whether the certificate in `cert_file` names every one of `names` and has not expired."""
    from cryptography import x509

    try:
        cert = x509.load_pem_x509_certificate(cert_file.read_bytes())
        alt = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    except (ValueError, x509.ExtensionNotFound):
        return False
    have = {str(n) for n in alt.get_values_for_type(x509.IPAddress)} | set(alt.get_values_for_type(x509.DNSName))
    fresh = cert.not_valid_after_utc > datetime.datetime.now(datetime.UTC) + datetime.timedelta(days=1)
    return fresh and all(n in have for n in names)


def _names(hosts: Iterable[str]) -> list[str]:
    names = ["localhost", "127.0.0.1", socket.gethostname(), socket.getfqdn()]
    names += [h for h in hosts if h not in ("0.0.0.0", "::", "[::]", "")]
    return list(dict.fromkeys(n for n in names if n))


def _make_certificates(names: list[str], days: int) -> tuple[str, str, str]:
    """PEM of a CA, of a server certificate it signed for `names`, and of that certificate's key
    (TLS libraries refuse a CA certificate as a server's own, hence two)."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

    now = datetime.datetime.now(datetime.UTC)
    not_before, not_after = now - datetime.timedelta(minutes=5), now + datetime.timedelta(days=days)
    ca_key, key = ec.generate_private_key(ec.SECP256R1()), ec.generate_private_key(ec.SECP256R1())
    ca_name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "quadftc bus CA")])
    ca = (
        x509.CertificateBuilder()
        .subject_name(ca_name)
        .issuer_name(ca_name)
        .public_key(ca_key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(not_before)
        .not_valid_after(not_after)
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(x509.KeyUsage(False, False, False, False, False, True, True, False, False), critical=True)
        .sign(ca_key, hashes.SHA256())
    )
    alt: list[x509.GeneralName] = []
    for n in names:
        try:
            alt.append(x509.IPAddress(ipaddress.ip_address(n)))
        except ValueError:
            alt.append(x509.DNSName(n))
    cert = (
        x509.CertificateBuilder()
        .subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, names[0])]))
        .issuer_name(ca_name)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(not_before)
        .not_valid_after(not_after)
        .add_extension(x509.SubjectAlternativeName(alt), critical=False)
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH]), critical=False)
        .sign(ca_key, hashes.SHA256())
    )
    pem = serialization.Encoding.PEM
    pem_key = key.private_bytes(pem, serialization.PrivateFormat.PKCS8, serialization.NoEncryption()).decode()
    return ca.public_bytes(pem).decode(), cert.public_bytes(pem).decode(), pem_key


# -- where a listener may listen ---------------------------------------------------------------------

_LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "::1", "[::1]")
_ENCRYPTED = ("tls", "quic")


def endpoint_host(endpoint: str) -> tuple[str, str, str]:
    """(protocol, host, port) of a Zenoh locator such as tcp/127.0.0.1:7447 or tls/[::1]:7447
    (metadata after '?' or '#' ignored)."""
    proto, _, rest = endpoint.partition("/")
    address = rest.split("?", 1)[0].split("#", 1)[0]
    host, _, port = address.rpartition(":")
    return proto, host, port


def is_loopback(endpoint: str) -> bool:
    proto, host, _ = endpoint_host(endpoint)
    return proto in ("unixsock-stream", "unixpipe") or host.lower() in _LOOPBACK_HOSTS or host.startswith("127.")


def network_listen_problem(endpoint: str) -> str | None:
    """Why listening on `endpoint` would open the bus to the network unencrypted, or None."""
    proto, host, port = endpoint_host(endpoint)
    if is_loopback(endpoint) or proto in _ENCRYPTED:
        return None
    return (
        f"{endpoint} would carry the bus over the network unencrypted: listen on tls/{host}:{port} "
        "instead (with a certificate and a credentials file), or on a loopback address"
    )
