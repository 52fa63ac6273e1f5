"""`quadftc demo`: `quadftc serve`, flying the paper's fault scenario in real time from the start."""

from __future__ import annotations

import argparse

from quadftc.cli import serve


def configure(parser: argparse.ArgumentParser) -> None:
    serve.configure(parser)  # the same options as serve


def main(args: argparse.Namespace) -> int:
    return serve.main(args, demo=True)
