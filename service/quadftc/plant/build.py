"""Build FMI 2.0 (or, asked for, FMI 3.0) Co-Simulation FMUs from C sources with the system C compiler.

`quadftc fmu build [--fmi 3] [--out PATH]` calls build_fmu(); the runner calls default_fmu() on
first use. Both versions compile the same model.c with their own FMI glue (fmu/src/fmi2Functions.c
or fmi3Functions.c) and a modelDescription.xml generated from the same variable table.
Builds land in the user cache (quadftc.resources.cache_dir()), keyed by a hash of everything
that goes into them (sources, generated XML/header, compiler and flags), never in the source tree.
Each build happens in a private temporary directory and the finished .fmu is moved into place
with os.replace, which is atomic: several processes may build at once and readers only ever see
a complete file.
"""

from __future__ import annotations

import hashlib
import os
import shlex
import shutil
import subprocess
import tempfile
import uuid
import zipfile
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import fmpy

from quadftc.params import ALLOCATION_CONST, ALLOCATION_PER_L, FLIGHT_S, INNER_PERIOD_S
from quadftc.plant.fmu_gen import (
    allocation_header,
    build_description_xml,
    model_description_xml,
    model_description_xml_fmi3,
    variables_header,
)
from quadftc.plant.fmu_vars import QUADROTOR_IDENTIFIER, QUADROTOR_VARIABLES, FmuVar
from quadftc.plant.interface import PlantError
from quadftc.plant.mapping import STATE
from quadftc.resources import c_compiler, cache_dir, fmu_source_dir

# Bump when the build procedure changes in a way the hashed inputs do not show.
# 2: outputs declared free of feedthrough (ModelSpec.no_feedthrough) in ModelStructure
BUILD_FORMAT = "2"
CFLAGS = ("-O2", "-fPIC", "-shared", "-fvisibility=hidden", "-Wall", "-Wextra")
FMI2_HEADERS = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")
FMI3_HEADERS = ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h")
FMI_VERSIONS = (2, 3)  # `quadftc fmu build --fmi`; the model header includes the FMI 2.0 types in both


@dataclass(frozen=True)
class ModelSpec:
    """One C model: its variable table and the folder with its config.h and model.c.

    The shared FMI glue (fmu/src/fmi2Functions.c, fmu/include/model.h) is added to every model;
    all sources are flattened into the FMU's sources/ folder, with the generated variables.h and
    `headers` (file name, text: further generated headers the model includes).
    """

    identifier: str
    description: str
    variables: tuple[FmuVar, ...]
    model_dir: Path
    step_size: float = INNER_PERIOD_S  # DefaultExperiment: the paper's inner-loop period [s]
    stop_time: float = FLIGHT_S  # DefaultExperiment: the paper's flight [s]
    headers: tuple[tuple[str, str], ...] = ()
    # outputs no input reaches at the same instant (the state): declared so in ModelStructure
    no_feedthrough: frozenset[str] = frozenset()


def quadrotor_spec() -> ModelSpec:
    return ModelSpec(
        identifier=QUADROTOR_IDENTIFIER,
        description="Quadrotor of Xu, Suleman & Shi, Automatica 153 (2023): eq. (1), (2), faults (5)",
        variables=QUADROTOR_VARIABLES,
        model_dir=fmu_source_dir() / QUADROTOR_IDENTIFIER,
        headers=(("allocation.h", allocation_header(ALLOCATION_CONST, ALLOCATION_PER_L)),),
        # model_calculate_outputs copies the state and the mass; the applied wrench and the
        # equivalent faults follow the commands and fault inputs set at the same instant
        no_feedthrough=frozenset((*STATE, "mass")),
    )


def _headers(fmi: int) -> tuple[str, ...]:
    return FMI2_HEADERS if fmi == 2 else FMI2_HEADERS + FMI3_HEADERS


def fmi_header_dir(fmi: int = 2) -> Path:
    """FMPy ships the FMI 2.0 and 3.0 headers; check they are where we expect."""
    d = Path(os.path.dirname(fmpy.__file__)) / "c-code"
    missing = [h for h in _headers(fmi) if not (d / h).is_file()]
    if missing:
        raise PlantError(f"FMI headers {missing} not found in {d} (is fmpy installed completely?)")
    return d


def _binary_dir(fmi: int) -> str:
    """The platform folder under binaries/: FMI 2.0 names it linux64, FMI 3.0 x86_64-linux."""
    return str(fmpy.platform if fmi == 2 else fmpy.platform_tuple)


@lru_cache(maxsize=8)
def _compiler_identity(cc: tuple[str, ...]) -> str:
    try:
        out = subprocess.run([*cc, "--version"], capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.TimeoutExpired) as e:
        raise PlantError(f"C compiler {' '.join(cc)!r} cannot be run: {e} (set $CC)") from e
    return out.stdout.splitlines()[0] if out.stdout else " ".join(cc)


def _sources(spec: ModelSpec, fmi: int = 2) -> dict[str, bytes]:
    """File name -> content for sources/ (flattened; generated files added by the caller)."""
    root = fmu_source_dir()
    paths = [root / "src" / f"fmi{fmi}Functions.c", root / "include" / "model.h"]
    paths += sorted(p for p in spec.model_dir.iterdir() if p.suffix in (".c", ".h"))
    generated = {"variables.h", *(name for name, _ in spec.headers)}
    files: dict[str, bytes] = {}
    for p in paths:
        if p.name in files or p.name in generated:
            raise PlantError(f"source file name {p.name!r} is used twice when flattening into sources/ ({p})")
        files[p.name] = p.read_bytes()
    for name, text in spec.headers:  # hashed with the sources: a changed header is a new FMU
        files[name] = text.encode()
    return files


@dataclass(frozen=True)
class _Plan:
    key: str
    files: dict[str, bytes]  # everything that goes into sources/
    model_description: str
    c_files: list[str]
    fmi: int = 2


def _plan(spec: ModelSpec, fmi: int = 2) -> _Plan:
    files = _sources(spec, fmi)
    cc = tuple(c_compiler())
    h = hashlib.sha256()
    # the model folder's location is not part of the key: the same sources give the same FMU
    what: tuple[object, ...] = (
        BUILD_FORMAT,
        spec.identifier,
        spec.description,
        spec.variables,
        spec.step_size,
        spec.stop_time,
        *([sorted(spec.no_feedthrough)] if spec.no_feedthrough else []),
        _compiler_identity(cc),
        cc,
        CFLAGS,
        fmpy.platform,
    )
    if fmi != 2:  # keeps the FMI 2.0 key (and so its cached builds) what it was
        what = (*what, f"fmi{fmi}")
    h.update(repr(what).encode())
    hdr = fmi_header_dir(fmi)
    for name in _headers(fmi):
        h.update((hdr / name).read_bytes())
    for name in sorted(files):
        h.update(name.encode() + b"\0" + files[name] + b"\0")
    key = h.hexdigest()
    guid = "{" + str(uuid.UUID(key[:32])) + "}"
    files["variables.h"] = variables_header(spec.identifier, spec.variables, guid).encode()
    c_files = sorted(n for n in files if n.endswith(".c"))
    if fmi == 2:
        xml = model_description_xml(
            spec.identifier,
            spec.variables,
            guid,
            spec.description,
            c_files,
            step_size=spec.step_size,
            stop_time=spec.stop_time,
            no_feedthrough=spec.no_feedthrough,
        )
    else:
        xml = model_description_xml_fmi3(
            spec.identifier,
            spec.variables,
            guid,
            spec.description,
            step_size=spec.step_size,
            stop_time=spec.stop_time,
            no_feedthrough=spec.no_feedthrough,
        )
        files["buildDescription.xml"] = build_description_xml(spec.identifier, c_files).encode()
    return _Plan(key=key, files=files, model_description=xml, c_files=c_files, fmi=fmi)


def _compile_into(spec: ModelSpec, plan: _Plan, staging: Path) -> None:
    src = staging / "sources"
    src.mkdir(parents=True)
    for name, content in plan.files.items():
        (src / name).write_bytes(content)
    (staging / "modelDescription.xml").write_text(plan.model_description, encoding="utf-8")
    bindir = staging / "binaries" / _binary_dir(plan.fmi)
    bindir.mkdir(parents=True)
    lib = bindir / (spec.identifier + fmpy.sharedLibraryExtension)
    # Compile from the staged sources/ only: proves the shipped sources are self-sufficient.
    cmd = [
        *c_compiler(),
        *CFLAGS,
        "-I",
        str(src),
        "-I",
        str(fmi_header_dir(plan.fmi)),
        "-o",
        str(lib),
        *[str(src / n) for n in plan.c_files],
        "-lm",
    ]
    try:
        res = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    except (OSError, subprocess.TimeoutExpired) as e:
        raise PlantError(f"building {spec.identifier}: cannot run the C compiler: {e}") from e
    if res.returncode != 0:
        raise PlantError(f"building {spec.identifier}: C compiler failed ({shlex.join(cmd)}):\n{res.stderr}")


def _zip_dir(staging: Path, target: Path) -> None:
    with zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as zf:
        for p in sorted(staging.rglob("*")):
            if p.is_file():
                zf.write(p, p.relative_to(staging).as_posix())


def _atomic_copy(src: Path, dst: Path) -> None:
    fd, tmp = tempfile.mkstemp(prefix=f".{dst.name}.", dir=dst.parent)
    os.close(fd)
    try:
        shutil.copyfile(src, tmp)
        os.replace(tmp, dst)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def build_model(
    spec: ModelSpec, out: str | Path | None = None, force: bool = False, cache: Path | None = None, fmi: int = 2
) -> Path:
    """Build `spec` as an FMI `fmi`.0 FMU into the cache (unless a matching build exists) and return
    its path; with `out`, also copy it there (a directory gets <identifier>.fmu)."""
    if fmpy.platform != "linux64":  # the cc command line below is the Linux one
        raise PlantError(f"building FMUs is only supported on linux64, not {fmpy.platform!r}")
    if fmi not in FMI_VERSIONS:
        raise PlantError(f"FMI version {fmi}: the FMUs are built as FMI {' or '.join(map(str, FMI_VERSIONS))}")
    plan = _plan(spec, fmi)
    cached = _cache_entry(spec, plan, fmi, cache)
    cached.parent.mkdir(parents=True, exist_ok=True)
    fmu_dir = cached.parent
    if force or not cached.is_file():
        with tempfile.TemporaryDirectory(prefix=f".build-{spec.identifier}-", dir=fmu_dir) as tmp:
            staging = Path(tmp) / "fmu"
            _compile_into(spec, plan, staging)
            archive = Path(tmp) / "out.fmu"
            _zip_dir(staging, archive)
            os.replace(archive, cached)  # atomic: concurrent builders each publish a complete file
    if out is None:
        return cached
    target = Path(out)
    if target.is_dir():
        target = target / f"{spec.identifier}.fmu"
    target.parent.mkdir(parents=True, exist_ok=True)
    _atomic_copy(cached, target)
    return target.resolve()


def _cache_entry(spec: ModelSpec, plan: _Plan, fmi: int, cache: Path | None) -> Path:
    root = Path(cache) if cache is not None else cache_dir()
    version = "" if fmi == 2 else f"fmi{fmi}-"
    return root / "fmu" / f"{spec.identifier}-{version}{plan.key[:16]}.fmu"


def built_model(spec: ModelSpec, fmi: int = 2) -> Path | None:
    """The cache's build of `spec`, or None when it has none (this compiles nothing)."""
    cached = _cache_entry(spec, _plan(spec, fmi), fmi, None)
    return cached if cached.is_file() else None


def build_fmu(out: str | Path | None = None, force: bool = False, fmi: int = 2) -> Path:
    """Build the built-in Quadrotor FMU (FMI 2.0, or 3.0); returns the .fmu path (the cache entry, or `out`)."""
    return build_model(quadrotor_spec(), out=out, force=force, fmi=fmi)


def default_fmu() -> Path:
    """The built-in Quadrotor FMU, built on first use into the cache."""
    return build_model(quadrotor_spec())
