"""docs/wire.md's layout tables are the codec's: every offset, size and type is read back out of
records the codec encodes, so the document cannot drift from the code."""

from __future__ import annotations

import re
import struct
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from quadftc.bus import codec, keys
from quadftc.bus.messages import Estimates, MPCStats, OuterSample, RotorCommand
from quadftc.plant.interface import PlantState

DOC = Path(__file__).resolve().parents[2] / "docs" / "wire.md"
_TYPES = {"f64": "d", "u8": "B", "u16": "H", "u32": "I", "u64": "Q", "char": "s"}
_SIZES = {"d": 8, "B": 1, "H": 2, "I": 4, "Q": 8, "s": 1}


def _sections() -> dict[str, tuple[str, list[list[str]]]]:
    """'### <title>' heading -> (heading line, rows of the first table under it)."""
    out, title, rows = {}, None, None
    for line in DOC.read_text(encoding="utf-8").splitlines():
        if line.startswith("#"):
            title, rows = (line[4:].split(":")[0], []) if line.startswith("### ") else (None, None)
            if title:
                out[title] = (line, rows)
        elif title and line.startswith("|"):
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            if not set("".join(cells)) <= set("-: "):
                rows.append(cells)
        elif title and rows:
            title = None  # the table ended
    return out


SECTIONS = _sections()


def _layout(title: str) -> list[dict]:
    rows = SECTIONS[title][1]
    names = rows[0]
    fields = [dict(zip(names, r, strict=True)) for r in rows[1:]]
    for f in fields:
        m = re.fullmatch(r"(f64|u8|u16|u32|u64|char)(?:\[(\d+)\])?", f["type"])
        assert m, f"{title}: unknown type {f['type']!r}"
        f["code"], f["count"] = _TYPES[m.group(1)], int(m.group(2) or 1)
        f["offset"], f["size"] = int(f["offset"]), int(f["size"])
        assert f["size"] == f["count"] * _SIZES[f["code"]], f"{title}: {f['field']} size vs type"
    return fields


def _struct(fields: list[dict]) -> struct.Struct:
    return struct.Struct(
        "<" + "".join(f"{f['count']}s" if f["code"] == "s" else f["code"] * f["count"] for f in fields)
    )


def _contiguous(fields: list[dict], start: int) -> int:
    at = start
    for f in fields:
        assert f["offset"] == at, f"{f['field']} at {f['offset']}, the previous field ends at {at}"
        at += f["size"]
    return at


def _read(fields: list[dict], buf: bytes) -> dict[str, object]:
    values = list(_struct(fields).unpack(buf[fields[0]["offset"] : fields[-1]["offset"] + fields[-1]["size"]]))
    out = {}
    for f in fields:
        n = 1 if f["code"] == "s" else f["count"]
        got, values = values[:n], values[n:]
        out[f["field"]] = got[0] if n == 1 else got
    return out


def test_the_header_table_is_the_codec_header():
    heading, _ = SECTIONS["Header"]
    fields = _layout("Header")
    assert _contiguous(fields, 0) == codec.HEADER.size == int(re.search(r"(\d+) bytes", heading).group(1))
    assert _struct(fields).format == codec.HEADER.format
    buf = codec.encode_command(RotorCommand(k=123456789, t=0.5, rotors=np.ones(4)))
    head = _read(fields, buf)
    assert head == {
        "magic": codec.MAGIC,
        "schema": codec.Schema.COMMAND,
        "version": codec.VERSION,
        "flags": 0,
        "k": 123456789,
        "t": 0.5,
    }


def _distinct(n: int, start: float) -> np.ndarray:
    return start + np.arange(n, dtype=float) / 8.0  # exact in binary: compared with ==


STATE = PlantState(
    k=7,
    t=0.14,
    p=_distinct(3, 1),
    v=_distinct(3, 2),
    q=_distinct(3, 3),
    omega=_distinct(3, 4),
    thrust=5.5,
    torque=_distinct(3, 6),
    sigma_T=0.875,
    sigma_tau=_distinct(3, 7),
    sigma_T0=2.25,
    sigma_tau0=_distinct(3, 8),
    mass=2.625,
)
STATS = MPCStats(success=True, iterations=17, solve_ms=3.5, fallback=False, relaxed=True, cost=12.25, retried=True)
SAMPLES = {
    codec.Schema.STATE: (STATE, codec.encode_state),
    codec.Schema.COMMAND: (RotorCommand(k=7, t=0.14, rotors=_distinct(4, 5)), codec.encode_command),
    codec.Schema.OUTER: (
        OuterSample(
            k=5,
            t=0.1,
            q_r=_distinct(3, 0.5),
            u_T=25.5,
            sigma_p=2.75,
            sigma_p0=_distinct(3, -1),
            s_p=_distinct(3, -2),
            stats=STATS,
        ),
        codec.encode_outer,
    ),
    codec.Schema.ESTIMATES: (
        Estimates(
            k=7, t=0.14, sigma_p=2.5, sigma_p0=_distinct(3, 1), sigma_q=_distinct(3, 4), sigma_q0=_distinct(3, 7)
        ),
        codec.encode_estimates,
    ),
}


def _expected(sample, name: str):
    if name == "flags":
        return None  # checked bit by bit below
    if name == "reserved":
        return [0, 0, 0]
    value = getattr(sample, name) if hasattr(sample, name) else getattr(sample.stats, name)
    return value if np.ndim(value) == 0 else list(np.asarray(value, float))


@pytest.mark.parametrize("schema", list(codec.Schema), ids=lambda s: s.name.lower())
def test_each_record_table_is_the_codec_layout(schema):
    title = f"Schema {int(schema)}"
    heading, _ = SECTIONS[title]
    fields = _layout(title)
    size = int(re.search(r"(\d+) bytes", heading).group(1))
    assert _contiguous(fields, codec.HEADER.size) == size == codec.SIZE[schema]
    assert f"`{codec.ENCODING[schema]}`" in heading
    sample, encode = SAMPLES[schema]
    buf = encode(sample)
    assert len(buf) == size
    for name, value in _read(fields, buf).items():
        want = _expected(sample, name)
        if want is not None:
            assert value == want, f"{title}: {name}"


def test_the_solve_flag_bits_are_the_codecs():
    flags_at = next(f["offset"] for f in _layout("Schema 3") if f["field"] == "flags")
    text = DOC.read_text(encoding="utf-8")
    table = text.split(f"Solve flags (byte {flags_at}):")[1].split("###")[0]
    bits = re.findall(r"^\|\s*(\d+)\s*\|\s*(\w+)\s*\|", table, re.M)
    assert sorted(name for _, name in bits) == ["fallback", "relaxed", "retried", "success"]
    outer = SAMPLES[codec.Schema.OUTER][0]
    for bit, name in bits:
        flags = {"success": False, "fallback": False, "relaxed": False, "retried": False, name: True}
        stats = MPCStats(iterations=1, solve_ms=1.0, cost=1.0, **flags)
        assert codec.encode_outer(replace(outer, stats=stats))[flags_at] == 1 << int(bit), name


def test_the_key_expressions_are_the_codes():
    text = DOC.read_text(encoding="utf-8")
    rid, name = "<run_id>", "<name>"
    documented = set(re.findall(r"`(quadftc/@v1/[^`]*)`", text))
    assert keys.PREFIX == "quadftc/@v1"
    for build in (keys.state, keys.outer, keys.cmd, keys.est, keys.fault, keys.events, keys.status):
        assert build("RID").replace("RID", rid) in documented, build.__name__
    for build in (keys.plant_token, keys.plant_start):
        assert build("NAME").replace("NAME", name) in documented, build.__name__
    assert keys.run_all("RID").replace("RID", rid) in documented


def test_the_json_encodings_are_the_codecs():
    text = DOC.read_text(encoding="utf-8")
    assert "`application/json;quadftc.<schema>.v1`" in text
    for schema, encoding in codec.JSON_ENCODING.items():
        assert encoding == f"application/json;quadftc.{schema}.v1"
        assert f"`quadftc.{schema}`" in text, schema
    for reason in codec.Reject:
        assert f"`{reason.value}`" in text, reason
