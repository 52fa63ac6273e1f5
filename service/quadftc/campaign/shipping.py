"""The files a flight needs, carried to the workers by Dask itself: no shared file system.

The client reads the FMU (and its mapping file) and the compiled MPC solvers it has built, and
registers a `ShipFiles` worker plugin holding their bytes; the scheduler hands the plugin to
every worker, present and future. On a worker the plugin writes the plant files into the
worker's own folder, named by their content digest, and the solver libraries into the worker's
compile cache under the names the code generator looks for (source hash, compiler, flags and
CasADi version in the name), so the worker finds them built and compiles nothing.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

from distributed.diagnostics.plugin import WorkerPlugin

from quadftc.resources import cache_dir
from quadftc.sim.scenario import ScenarioSpec

LOCAL: dict[str, Path] = {}  # on a worker: shipped file name -> where the plugin wrote it


def shipped_name(path: str | Path) -> str:
    """A file's name on the workers: its content digest, with its suffix (the mapping reader
    tells TOML from JSON by it)."""
    path = Path(path)
    return hashlib.sha256(path.read_bytes()).hexdigest()[:24] + path.suffix


def local_path(name: str) -> Path:
    """Where the plugin put a shipped file on this worker; a LookupError if it never came."""
    try:
        return LOCAL[name]
    except KeyError:
        raise LookupError(f"the file {name} was not shipped to this worker") from None


def _write_atomic(path: Path, data: bytes) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".ship-")
    with os.fdopen(fd, "wb") as fh:
        fh.write(data)
    os.replace(tmp, path)  # a reader sees the whole file or none


@dataclass
class ShipFiles(WorkerPlugin):
    """Plant files (`files`, by shipped name) and solver libraries (`solvers`, by library name)."""

    files: dict[str, bytes] = field(default_factory=dict)
    solvers: dict[str, bytes] = field(default_factory=dict)

    @property
    def name(self) -> str:  # one plugin per set of files: registering the same set again is a no-op
        digest = hashlib.sha256("\n".join(sorted(self.files) + sorted(self.solvers)).encode()).hexdigest()[:16]
        return f"quadftc-files-{digest}"

    def setup(self, worker) -> None:
        folder = Path(worker.local_directory) / "quadftc-files"
        folder.mkdir(parents=True, exist_ok=True)
        for fname, data in self.files.items():
            path = folder / fname
            if not path.exists():
                _write_atomic(path, data)
            LOCAL[fname] = path
        mpc = cache_dir() / "mpc"
        mpc.mkdir(parents=True, exist_ok=True)
        for lib, data in self.solvers.items():
            if not (mpc / lib).exists():
                _write_atomic(mpc / lib, data)


def solver_libraries(specs: Iterable[ScenarioSpec]) -> dict[str, Path]:
    """The compiled solver libraries these flights use, built here first (once per NLP)."""
    from quadftc.codegen import SOLVERS
    from quadftc.control.mpc.build import build, build_key

    libs: dict[str, Path] = {}
    seen = set()
    for spec in specs:
        cfg = spec.controller_config
        key = build_key(cfg)
        if key in seen or cfg.mpc.solver != "fast" or not cfg.mpc.codegen:
            continue
        seen.add(key)
        info = build(cfg, SOLVERS).info
        if info is not None and info.compiled:
            libs[Path(info.library).name] = Path(info.library)
    return libs


def plugin_for(plant_files: Iterable[Path], specs: Iterable[ScenarioSpec]) -> ShipFiles:
    files = {shipped_name(p): Path(p).read_bytes() for p in plant_files}
    solvers = {name: path.read_bytes() for name, path in solver_libraries(specs).items()}
    return ShipFiles(files, solvers)
