"""The bus security options that `quadftc plant` and `quadftc run` share: a credentials file and
TLS files (Zenoh's user/password authentication and tls/ endpoints, quadftc.bus.security)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the CLI imports zenoh only when a subcommand runs
    from quadftc.bus.security import BusAuth, TlsFiles


def configure(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("bus security")
    group.add_argument(
        "--credentials",
        metavar="FILE",
        default=None,
        help="bus credentials file (one line user:password): presented when connecting, and the only pair "
        "this side's listeners accept. A service's file is bus/credentials in its data directory "
        "(`quadftc serve` prints its path)",
    )
    group.add_argument(
        "--tls-ca",
        metavar="FILE",
        default=None,
        help="certificate that a tls/ endpoint connected to must be signed by (a service's: bus/tls/ca.pem in "
        "its data directory)",
    )
    group.add_argument("--tls-certificate", metavar="FILE", default=None, help="certificate a tls/ listener presents")
    group.add_argument("--tls-key", metavar="FILE", default=None, help="private key of --tls-certificate")


def security(
    args: argparse.Namespace, listen: tuple[str, ...], connect: tuple[str, ...]
) -> tuple[BusAuth | None, TlsFiles | None]:
    """The auth and TLS files the options name; ValueError (the user's words) for a combination
    that would not work or would open the bus to the network."""
    from quadftc.bus.security import BusAuth, TlsFiles, is_loopback, network_listen_problem

    for ep in listen:
        problem = network_listen_problem(ep)
        if problem is not None:
            raise ValueError(problem)
        if not is_loopback(ep) and args.credentials is None:
            raise ValueError(f"listening on {ep} needs --credentials FILE: whoever reaches it could join the bus")
    if any(ep.startswith("tls/") for ep in listen) and not (args.tls_certificate and args.tls_key):
        raise ValueError("a tls/ listen endpoint needs --tls-certificate and --tls-key")
    if any(ep.startswith("tls/") for ep in connect) and args.tls_ca is None:
        raise ValueError(
            "a tls/ connect endpoint needs --tls-ca FILE: the certificate the other side is checked against"
        )
    auth = BusAuth.from_file(args.credentials) if args.credentials else None
    files = [args.tls_ca, args.tls_certificate, args.tls_key]
    for f in files:
        if f is not None and not Path(f).is_file():
            raise ValueError(f"no such file: {f}")
    tls = None
    if any(files):
        tls = TlsFiles(ca=_path(args.tls_ca), certificate=_path(args.tls_certificate), key=_path(args.tls_key))
    return auth, tls


def _path(name: str | None) -> Path | None:
    return None if name is None else Path(name).resolve()
