"""Plants a run can fly: the built-in Quadrotor FMU and FMUs uploaded with a variable mapping.

An upload is accepted only after (1) the archive is checked here: a zip whose every member is a
plain file or folder under the archive root (no absolute paths, no `..`, no symlinks or other
special files, no encryption), within the unpacked-size budget, with a modelDescription.xml; and
(2) a child process (quadftc.api.fmu_check) validated the model description and loaded the FMU
through the plant runner with the mapping. Nothing is kept of a refused upload.
"""

from __future__ import annotations

import base64
import binascii
import builtins
import hashlib
import json
import logging
import os
import shutil
import stat
import subprocess
import sys
import tempfile
import time
import uuid
import zipfile
from pathlib import Path, PurePosixPath

from quadftc.api.errors import Conflict, Invalid, NotFound
from quadftc.api.schemas import BUILTIN_PLANT, PlantCreate
from quadftc.api.settings import Settings
from quadftc.bus.directory import REMOTE_PREFIX
from quadftc.engine import PlantRef
from quadftc.sim.scenario import VehicleSpec
from quadftc.store import Store

log = logging.getLogger(__name__)

MAX_MEMBERS = 10_000
# what an upload's check records of what a run will need (its info): the disturbances it has no
# inputs for, the initial-state parameters it lacks, the vehicle it gives the controller
CHECKED = ("missing_inputs", "missing_initial", "vehicle")
FMU_FILE = "model.fmu"
MAPPING_FILE = "mapping.json"
BUILTIN = {
    "id": BUILTIN_PLANT,
    "name": "Quadrotor",
    "kind": "builtin",
    "mapping": None,
    "info": {
        "model_name": "Quadrotor",
        "fmi_version": "2.0",
        "description": "the built-in FMU, built from fmu/ on first use",
    },
    "created_at": None,
}


def decode_upload(data: str, limit: int) -> bytes:
    if len(data) > limit * 4 // 3 + 4:
        raise Invalid(f"the FMU is larger than the {limit} byte upload limit")
    try:
        raw = base64.b64decode(data, validate=True)
    except (binascii.Error, ValueError) as exc:
        raise Invalid(f"fmu_base64 is not valid base64: {exc}") from None
    if len(raw) > limit:
        raise Invalid(f"the FMU is larger than the {limit} byte upload limit")
    return raw


def check_archive(fmu: Path, max_unpacked: int) -> list[str]:
    """Refuse what is not a plain, bounded zip of relative paths; the member names when accepted.
    The budget holds the sizes the archive declares; extraction (zipfile) never writes a member
    past its declared size, so a member that lies about it fails instead of unpacking further."""
    try:
        archive = zipfile.ZipFile(fmu)
    except (zipfile.BadZipFile, ValueError) as exc:
        raise Invalid(f"not an FMU: not a zip archive ({exc})") from None
    with archive:
        infos = archive.infolist()
        if len(infos) > MAX_MEMBERS:
            raise Invalid(f"the archive has {len(infos)} members, more than {MAX_MEMBERS}")
        names: set[str] = set()
        total = 0
        for info in infos:
            name = info.filename
            if "\\" in name or "\0" in name:
                raise Invalid(f"archive member {name!r}: backslashes and NUL are not allowed in paths")
            path = PurePosixPath(name)
            if path.is_absolute() or (path.parts and ":" in path.parts[0]):
                raise Invalid(f"archive member {name!r}: absolute paths are not allowed")
            if ".." in path.parts:
                raise Invalid(f"archive member {name!r}: '..' (path traversal) is not allowed")
            kind = stat.S_IFMT(info.external_attr >> 16)
            if kind == stat.S_IFLNK:
                raise Invalid(f"archive member {name!r}: symbolic links are not allowed")
            if kind not in (0, stat.S_IFREG, stat.S_IFDIR):
                raise Invalid(f"archive member {name!r}: only files and folders are allowed")
            if info.flag_bits & 0x1:
                raise Invalid(f"archive member {name!r}: encrypted members are not allowed")
            key = name.rstrip("/")
            if key in names:
                raise Invalid(f"archive member {name!r} appears twice")
            names.add(key)
            total += info.file_size
            if total > max_unpacked:
                raise Invalid(
                    f"the archive unpacks to more than {max_unpacked} bytes, the service's budget "
                    "(settings: max_unpacked_bytes)"
                )
        if "modelDescription.xml" not in names:
            raise Invalid("not an FMU: no modelDescription.xml at the archive root")
        try:
            bad = archive.testzip()
        except (zipfile.BadZipFile, OSError, EOFError, NotImplementedError) as exc:
            raise Invalid(f"the archive is broken: {exc}") from None
        if bad is not None:
            raise Invalid(f"the archive is broken: member {bad!r} fails its CRC check")
    return sorted(names)


def check_mapping(mapping: dict | None) -> None:
    """The mapping's own structure, before any FMU is loaded."""
    if mapping is None:
        return
    from quadftc.plant.interface import MappingError
    from quadftc.plant.mapping import Mapping

    try:
        Mapping.from_dict(mapping, source="(upload)")
    except MappingError as exc:
        raise Invalid(f"mapping: {exc}") from None


def in_user_terms(text: str, fmu: Path | None, mapping: Path | None, name: str) -> str:
    """`text` with the server's paths of a plant's files replaced by what the user sent."""
    for path, label in ((mapping, f"the mapping of plant {name}"), (fmu, f"the FMU of plant {name}")):
        if path is not None:
            text = text.replace(str(path), label)
    return text


def check_in_child(fmu: Path, mapping: Path | None, timeout_s: float, name: str = "(upload)") -> dict:
    """The verdict of `_check_in_child`, its refusals in terms of the upload (never a server path)."""
    try:
        return _check_in_child(fmu, mapping, timeout_s, name)
    except Invalid as exc:
        raise Invalid(in_user_terms(str(exc), fmu, mapping, name)) from None


# The child imports the service's own quadftc (the folder this package was imported from, not
# anything the environment names), so the checker and the service that reads its verdict agree.
_PACKAGE_ROOT = str(Path(__file__).resolve().parents[2])
_CHILD = (
    f"import runpy, sys; sys.path.insert(0, {_PACKAGE_ROOT!r}); "
    "runpy.run_module('quadftc.api.fmu_check', run_name='__main__', alter_sys=True)"
)


def _check_in_child(fmu: Path, mapping: Path | None, timeout_s: float, name: str) -> dict:
    """The info of the child's verdict (a refusal raises Invalid)."""
    verdict = verdict_in_child(fmu, mapping, timeout_s)
    if not verdict.get("ok"):
        raise Invalid(f"FMU refused (plant {name}): " + "; ".join(verdict.get("problems") or ["no reason given"]))
    return verdict.get("info", {})


def verdict_in_child(fmu: Path, mapping: Path | None, timeout_s: float) -> dict:
    """Validate and load the FMU in a child process: its verdict ({ok, problems, info}; Invalid
    when the child gives none).

    The child is isolated from what the service's environment could slip into it: `python -I`
    with the service's own package first on sys.path (no PYTHONPATH, no user site, neither the
    working directory nor the script's folder on sys.path), started in a fresh private folder that
    is also its TMPDIR, so the copy of the FMU it unpacks there is removed with the folder even
    when the FMU crashes the child."""
    with tempfile.TemporaryDirectory(prefix="quadftc-check-") as work:
        env = {**os.environ, "TMPDIR": work, "TEMP": work, "TMP": work}
        cmd = [sys.executable, "-I", "-c", _CHILD, str(fmu)] + ([str(mapping)] if mapping else [])
        try:
            done = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s, cwd=work, env=env)
        except subprocess.TimeoutExpired:
            raise Invalid(f"the FMU did not load within {timeout_s:.0f} s") from None
    if done.returncode < 0:
        raise Invalid(f"loading the FMU crashed its checker process (signal {-done.returncode})")
    try:
        verdict = json.loads(done.stdout.strip().splitlines()[-1])
    except (IndexError, ValueError):
        log.error("fmu_check gave no verdict (exit %d): %s", done.returncode, done.stderr[-2000:])
        raise Invalid(
            f"the FMU checker ended without a verdict (exit {done.returncode}): {done.stderr.strip()[-500:]}"
        ) from None
    return verdict


def with_stated(mapping: dict | None, stated: dict[str, float]) -> dict | None:
    """The mapping with the upload's stated Table 1 values the FMU can be told (those its signals
    map; with no mapping, all of them, by standard name) in its `parameters`, so the FMU flies them."""
    from quadftc.plant.mapping import PARAMETERS

    told = {k: v for k, v in stated.items() if k in PARAMETERS and (mapping is None or k in mapping.get("signals", {}))}
    if not told:
        return mapping
    base = mapping if mapping is not None else {}
    own = base.get("parameters", {})
    if not isinstance(own, dict):
        return mapping  # check_mapping refuses it in the mapping's own words
    clash = [f"{k} = {v:g} (the mapping gives {own[k]:g})" for k, v in told.items() if k in own and own[k] != v]
    if clash:
        raise Invalid(f"the upload states {', '.join(clash)}: give each parameter once")
    return {**base, "parameters": {**own, **told}}


def vehicle_of(from_fmu: dict[str, float], mapping: dict | None, stated: dict[str, float], name: str) -> VehicleSpec:
    """The vehicle a plant gives the controller: the FMU's mapped parameters at their start values
    ("fmu"), the values the upload states, set into the FMU through the mapping or, where the FMU
    has no parameter for one, taken at the upload's word ("upload"), Table 1 for the rest."""
    given = {**stated, **((mapping or {}).get("parameters") or {})}
    try:
        return VehicleSpec.of(from_fmu, given)
    except ValueError as exc:
        raise Invalid(f"plant {name}: its vehicle parameters are out of range: {exc}") from None


def write_private(path: Path, data: bytes) -> None:
    """Write a file only the service's user can read (0600)."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "wb") as f:
        f.write(data)


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as f:
        while chunk := f.read(1 << 20):
            digest.update(chunk)
    return digest.hexdigest()


class PlantRegistry:
    def __init__(self, settings: Settings, store: Store, bus=None):
        self.settings = settings
        self.store = store
        self.bus = bus

    def list(self) -> list[dict]:
        uploaded = [{**r, "kind": "uploaded"} for r in self.store.list_plants()]
        return [BUILTIN, *uploaded, *self._remote()]

    # builtins.list: in this class `list` names the method above
    def _remote(self) -> builtins.list[dict]:
        return list(getattr(self.bus, "plants", lambda: [])())  # plant nodes seen over Zenoh

    def get(self, plant_id: str) -> dict:
        if plant_id == BUILTIN_PLANT:
            return BUILTIN
        for remote in self._remote():
            if remote["id"] == plant_id:
                return remote
        record = self.store.get_plant(plant_id)
        if record is None:
            raise NotFound(f"unknown plant {plant_id!r}")
        return {**record, "kind": "uploaded"}

    def new_folder(self) -> tuple[str, Path]:
        """A fresh plant id and its private folder, where an upload is written before it is checked."""
        plant_id = uuid.uuid4().hex[:12]
        folder = self.settings.plants_dir / plant_id
        folder.mkdir(parents=True, mode=0o700)
        return plant_id, folder

    def create(self, body: PlantCreate) -> dict:
        """An upload in the JSON form (the FMU in base64)."""
        raw = decode_upload(body.fmu_base64, self.settings.max_upload_bytes)
        plant_id, folder = self.new_folder()
        try:
            write_private(folder / FMU_FILE, raw)
        except BaseException:
            shutil.rmtree(folder, ignore_errors=True)
            raise
        return self.accept(plant_id, folder, body.name, body.mapping, body.stated())

    def accept(self, plant_id: str, folder: Path, name: str, mapping: dict | None, stated: dict | None = None) -> dict:
        """Check the FMU written to `folder` and record it; the folder is removed if it is refused."""
        try:
            fmu = folder / FMU_FILE
            check_archive(fmu, self.settings.max_unpacked_bytes)
            mapping = with_stated(mapping, stated or {})
            check_mapping(mapping)
            mapping_file = None
            if mapping is not None:
                mapping_file = folder / MAPPING_FILE
                write_private(mapping_file, json.dumps(mapping, indent=2).encode())
            info = check_in_child(fmu, mapping_file, self.settings.fmu_check_timeout_s, repr(name))
            info.update(sha256=_sha256(fmu), size=fmu.stat().st_size)
            from_fmu = info.pop("parameters", {})
            info["vehicle"] = vehicle_of(from_fmu, mapping, stated or {}, repr(name)).model_dump()
            record = {
                "id": plant_id,
                "name": name,
                "filename": str(fmu.relative_to(self.settings.data_dir)),
                "mapping": mapping,
                "info": info,
                "created_at": time.time(),
            }
            self.store.insert_plant(record).result()
        except BaseException:
            shutil.rmtree(folder, ignore_errors=True)
            raise
        return {**record, "kind": "uploaded"}

    def ref(self, plant_id: str) -> PlantRef:
        """What an engine needs to fly `plant_id` (Invalid: a create request naming an unknown plant)."""
        if plant_id == BUILTIN_PLANT:
            return PlantRef(BUILTIN_PLANT)
        if plant_id.startswith(REMOTE_PREFIX):
            name = plant_id[len(REMOTE_PREFIX) :]
            if self.bus is None or not self.bus.has(name):
                raise Invalid(f"no remote plant node {name!r} is announced (see GET /api/plants)")
            info = self.bus.info(name)
            return PlantRef(
                plant_id,
                remote=name,
                session=self.bus.session,
                name=f"{name!r} (remote node)",
                missing_inputs=() if info is None else info.missing_inputs,
                missing_initial=() if info is None else info.missing_initial,
                vehicle=None if info is None else info.vehicle.model_dump(),
            )
        record = self.store.get_plant(plant_id)
        if record is None:
            raise Invalid(f"unknown plant {plant_id!r} (see GET /api/plants)")
        record = self._checked(record)
        fmu = self.settings.data_dir / record["filename"]
        return PlantRef(
            plant_id,
            fmu,
            None if record["mapping"] is None else fmu.parent / MAPPING_FILE,
            name=f"{record['name']!r} ({plant_id})",
            missing_inputs=tuple((record.get("info") or {}).get("missing_inputs", ())),
            missing_initial=tuple((record.get("info") or {}).get("missing_initial", ())),
            vehicle=(record.get("info") or {}).get("vehicle"),
        )

    def _checked(self, record: dict) -> dict:
        """`record` with what an upload's check records of what a run will need (CHECKED): a
        plant stored before one of them was recorded is checked again, once, and keeps them."""
        info = record.get("info") or {}
        if all(key in info for key in CHECKED):
            return record
        name = repr(record["name"])
        fmu = self.settings.data_dir / record["filename"]
        mapping_file = None if record["mapping"] is None else fmu.parent / MAPPING_FILE
        try:
            verdict = verdict_in_child(fmu, mapping_file, self.settings.fmu_check_timeout_s)
        except Invalid as exc:
            verdict = {"problems": [str(exc)]}
        found = verdict.get("info") or {}
        if "missing_inputs" not in found:  # it no longer loads at all
            why = "; ".join(verdict.get("problems") or ["no reason given"])
            raise Invalid(
                in_user_terms(f"plant {name} no longer loads ({why}): upload it again", fmu, mapping_file, name)
            )
        vehicle = (
            info.get("vehicle") or vehicle_of(found.get("parameters", {}), record["mapping"], {}, name).model_dump()
        )
        info = {**info, "missing_inputs": found["missing_inputs"], "missing_initial": found["missing_initial"]}
        info["vehicle"] = vehicle
        self.store.update_plant_info(record["id"], info).result()
        log.info("plant %s (%s): checked again for what its upload did not record", record["id"], name)
        return {**record, "info": info}

    def delete(self, plant_id: str, in_use: bool) -> None:
        if plant_id == BUILTIN_PLANT:
            raise Conflict("the built-in plant cannot be deleted")
        record = self.get(plant_id)
        if in_use:
            raise Conflict(f"plant {plant_id} is flying in a live run")
        self.store.delete_plant(plant_id).result()
        shutil.rmtree((self.settings.data_dir / record["filename"]).parent, ignore_errors=True)
