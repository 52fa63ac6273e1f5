"""The MPC's stateful helpers, kept out of the pure controller: C code generation and the compile
cache in the user cache folder, the per-process cache of built solvers, and the lock that makes
IPOPT calls take turns. `SOLVERS` is the process's one instance (a quadftc.control.mpc.Solvers);
the sim layer hands it to every controller it builds.
"""

from __future__ import annotations

import hashlib
import logging
import os
import subprocess
import tempfile
import threading
import time
from collections.abc import Callable, Hashable
from pathlib import Path
from typing import Any, TypeVar

import casadi as ca

from quadftc.control.mpc import BuildInfo
from quadftc.resources import c_compiler, cache_dir

T = TypeVar("T")
_log = logging.getLogger(__name__)
_FLAGS = ("-O2", "-fPIC", "-shared")


def compile_function(fn: ca.Function) -> tuple[ca.Function, BuildInfo]:
    """Generate C for `fn` and compile it once into the user cache, keyed by the source's hash.
    Any failure (no compiler, compile error, unwritable cache) falls back to `fn` itself and is
    logged as a warning."""
    t0 = time.perf_counter()
    try:
        lib = _compiled_library(fn)
        compiled = ca.external(fn.name(), str(lib))
        return compiled, BuildInfo(True, str(lib), "", time.perf_counter() - t0)
    except (OSError, subprocess.SubprocessError, RuntimeError) as exc:
        detail = exc.stderr.decode(errors="replace")[-500:] if isinstance(exc, subprocess.CalledProcessError) else ""
        note = f"{type(exc).__name__}: {exc} {detail}".strip()
        _log.warning("quadftc MPC: C compilation failed, using the interpreted solver (%s)", note)
        return fn, BuildInfo(False, "", note, time.perf_counter() - t0)


def is_compiled(fn: ca.Function) -> bool:
    """Whether the cache holds `fn`'s shared library already (nothing is compiled to find out)."""
    folder = cache_dir() / "mpc"
    if not folder.is_dir():
        return False
    with tempfile.TemporaryDirectory(dir=folder) as tmp:
        return _library_path(fn, Path(tmp), folder, c_compiler()).exists()


def _library_path(fn: ca.Function, tmp: Path, folder: Path, cc: list[str]) -> Path:
    """Where `fn`'s library is (or goes) in `folder`, named by the hash of the C it generates in
    `tmp` and of the compiler `cc` that builds it."""
    gen = ca.CodeGenerator(fn.name() + ".c", {"with_header": False})
    gen.add(fn)
    gen.generate(str(tmp) + os.sep)
    src = (tmp / (fn.name() + ".c")).read_bytes()
    version = ca.__version__  # type: ignore[attr-defined]  # set at import, absent from the stubs
    digest = hashlib.sha256(src + " ".join([*cc, *_FLAGS, version]).encode()).hexdigest()[:16]
    return folder / f"{fn.name()}_{digest}.so"


def _compiled_library(fn: ca.Function) -> Path:
    """The shared library of `fn` in the cache, compiled by $CC (default cc) if not there yet."""
    folder = cache_dir() / "mpc"
    folder.mkdir(parents=True, exist_ok=True)
    cc = c_compiler()
    with tempfile.TemporaryDirectory(dir=folder) as tmp:
        lib = _library_path(fn, Path(tmp), folder, cc)
        src_path = Path(tmp) / (fn.name() + ".c")
        if not lib.exists():
            tmp_lib = Path(tmp) / "out.so"
            subprocess.run(
                [*cc, *_FLAGS, str(src_path), "-o", str(tmp_lib), "-lm"],
                check=True,
                capture_output=True,
                timeout=300,
            )
            os.replace(tmp_lib, lib)  # atomic: concurrent builders race harmlessly
    return lib


class CompiledSolvers:
    """A quadftc.control.mpc.Solvers that compiles, caches and serialises.

    Built solvers are kept for the life of the process, one per build key, so every controller
    of the same NLP shares one compiled function (building and compiling take seconds)."""

    def __init__(self) -> None:
        self._built: dict[Hashable, Any] = {}
        self._build_lock = threading.Lock()
        # IPOPT's linear solver (MUMPS, as CasADi ships it) is not thread-safe: two solves at once
        # in one process (the service flies each run's controller in a thread of its own) crash
        # the process. The solves are milliseconds long, so they take turns; the "fast" solver
        # needs no lock.
        self._ipopt_lock = threading.Lock()

    def shared(self, key: Hashable, make: Callable[[], T]) -> T:
        with self._build_lock:  # one build per key, even when two runs start at once
            if key not in self._built:
                self._built[key] = make()
            return self._built[key]

    @property
    def builds(self) -> int:
        """How many solvers this process has built (one per NLP: bounds are parameters, not part of it)."""
        with self._build_lock:
            return len(self._built)

    def compile(self, fn: ca.Function) -> tuple[ca.Function, BuildInfo]:
        return compile_function(fn)

    def call_ipopt(self, solver: ca.Function, **args: Any) -> tuple[dict, dict]:
        with self._ipopt_lock:  # one IPOPT solve at a time in this process; stats() is the last call's
            sol = solver(**args)
            return sol, solver.stats()


SOLVERS = CompiledSolvers()


def generate_c(functions: tuple[ca.Function, ...], name: str) -> tuple[str, str]:
    """(the .c, the .h) of one C file with all `functions`, by CasADi's CodeGenerator: what a C
    program (a controller FMU) links to run them. The functions stay hidden in a shared library
    built with -fvisibility=hidden: CASADI_SYMBOL_EXPORT is defined empty, so two libraries in one
    process (the Python controller's compiled solver and an FMU) never bind each other's symbols."""
    gen = ca.CodeGenerator(name + ".c", {"with_header": True})
    for fn in functions:
        gen.add(fn)
    with tempfile.TemporaryDirectory() as tmp:
        gen.generate(tmp + os.sep)
        c_text = (Path(tmp) / (name + ".c")).read_text()
        h_text = (Path(tmp) / (name + ".h")).read_text()
    return "#define CASADI_SYMBOL_EXPORT\n" + c_text, h_text
