"""`quadftc credentials DIR [--host NAME ...]`: the files a bus across machines needs, made once.

DIR/credentials (0600): one line user:password, for --credentials on both sides; DIR/cert.pem and
DIR/key.pem (0600): what a tls/ listener presents (--tls-certificate, --tls-key); DIR/ca.pem: what
the connecting side checks it against (--tls-ca). With --plant NAME, plant NAME gets a user of its
own: a line in DIR/credentials and that line alone in DIR/plants/NAME, for that plant's
--credentials; a service given DIR/credentials confines it to NAME's runs. Files that exist are
kept (the certificate is made anew when it does not name every --host).
"""

from __future__ import annotations

import argparse


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("dir", help="folder for credentials, ca.pem, cert.pem, key.pem (made 0700)")
    parser.add_argument(
        "--host",
        action="append",
        default=[],
        metavar="NAME",
        help="a name or address the listening side is reached by (repeatable; localhost, 127.0.0.1 and this "
        "machine's names are always in)",
    )
    parser.add_argument("--user", default="plant", help="the user of a new credentials file (default plant)")
    parser.add_argument(
        "--plant",
        action="append",
        default=[],
        metavar="NAME",
        help="give plant NAME a user of its own (repeatable): DIR/plants/NAME is its --credentials",
    )


def main(args: argparse.Namespace) -> int:
    """Make (or keep) the files and say which option takes which."""
    import sys
    from pathlib import Path

    from quadftc.bus.security import ensure_credentials, issue_plant_credentials, self_signed

    folder = Path(args.dir)
    try:
        ensure_credentials(folder / "credentials", args.user)
        own = {name: issue_plant_credentials(folder / "credentials", name) for name in args.plant}
        tls = self_signed(folder, args.host)
    except (OSError, ValueError) as exc:
        print(f"quadftc credentials: {exc}", file=sys.stderr)
        return 2
    print(f"--credentials     {folder / 'credentials'}  (both sides; keep it secret)")
    for name, path in own.items():
        print(f"--credentials     {path}  (plant {name} alone: quadftc plant --name {name})")
    print(f"--tls-certificate {tls.certificate}  --tls-key {tls.key}  (the listening side)")
    print(f"--tls-ca          {tls.ca}  (the connecting side)")
    return 0
