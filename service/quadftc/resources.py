"""Where the shipped non-Python files (FMU sources, dashboard) are, installed or in a checkout, where
builds are cached, and which C compiler builds them."""

from __future__ import annotations

import os
import shlex
from pathlib import Path

_PKG = Path(__file__).resolve().parent


def _shipped(name: str) -> Path:
    installed = _PKG / "_data" / name
    if installed.is_dir():
        return installed
    checkout = _PKG.parent.parent / name  # editable install or a checkout: service/quadftc -> the repository root
    if checkout.is_dir():
        return checkout
    raise FileNotFoundError(f"quadftc: shipped folder {name!r} not found (looked in {installed} and {checkout})")


def fmu_source_dir() -> Path:
    """The C sources of the built-in quadrotor FMU."""
    return _shipped("fmu")


def web_dir() -> Path:
    """The static dashboard served at /."""
    return _shipped("web")


def cache_dir() -> Path:
    """Per-user cache (built FMUs); never inside the source tree. Override with QUADFTC_CACHE."""
    root = os.environ.get("QUADFTC_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "quadftc"
    )
    path = Path(root)
    path.mkdir(parents=True, exist_ok=True)
    return path


def c_compiler() -> list[str]:
    """The C compiler's command: $CC as make reads it (it may carry words, e.g. "ccache gcc"), else cc."""
    return shlex.split(os.environ.get("CC") or "cc")
