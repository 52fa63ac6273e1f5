"""A run as an MCAP file that opens in Foxglove: the 3D path and every telemetry column as plots.

Channels (JSON message encoding; log time = the step's simulation time t = k Δ):
- Foxglove's well-known types for the 3D panel and the log: `/vehicle/pose` (foxglove.PoseInFrame)
  and `/tf` (foxglove.FrameTransform, world -> quadrotor) at every step, `/vehicle/path` and
  `/reference/path` (foxglove.SceneUpdate line strips), `/events` (foxglove.Log, one per event).
- JSON-schema channels for the rest, one message per step each: `/quadftc/<group>` holding the
  group's telemetry columns under their CSV names (state, tracking, commands, wrench, estimates,
  mpc; a column in none of them lands in `/quadftc/other`). Together they hold every column once,
  so the CSV export can be rebuilt from them value for value: NaN is null, ±infinity the strings
  "Infinity"/"-Infinity" (JSON has neither), floats are written in their shortest exact form.
"""

from __future__ import annotations

import json
import math
from typing import IO, Any

import numpy as np
from mcap.writer import CompressionType, Writer

import quadftc
from quadftc.control.geometry import euler_zyx_to_wxyz
from quadftc.export import foxglove
from quadftc.export.run_log import RunLog
from quadftc.sim.telemetry import COLUMNS, INDEX, span
from quadftc.types import FloatArray

WORLD, BODY = "world", "quadrotor"
PATH_SEGMENT_STEPS = 50  # rows per /vehicle/path entity: the flown path grows by one strip at a time
VEHICLE_RGBA = (0.95, 0.45, 0.1, 1.0)
REFERENCE_RGBA = (0.2, 0.5, 0.95, 0.8)

# (topic suffix, schema title, column-name prefixes); a column goes to the first group that claims it.
_GROUPS: tuple[tuple[str, str, tuple[str, ...]], ...] = (
    ("state", "quadftc.State", ("k", "t", "p_", "v_", "q_", "omega_", "mass")),
    ("tracking", "quadftc.Tracking", ("pd_", "vd_", "err")),
    ("commands", "quadftc.Commands", ("qr_", "uT", "u_tau_", "rotor_")),
    ("wrench", "quadftc.AppliedWrench", ("thrust", "torque_")),
    ("estimates", "quadftc.Estimates", ("sigma_",)),
    ("mpc", "quadftc.MpcStats", ("outer", "mpc_")),
)
_GROUP_DOC = {
    "state": "the plant's state: p [m], v [m/s], q = (phi, theta, psi) [rad], omega [rad/s], mass [kg]",
    "tracking": "the reference p_d [m], its rate [m/s] and the position error ||p - p_d|| [m]",
    "commands": "the controller's outputs: q^r [rad], u_T [N], u_tau [N m], rotor thrusts [N]",
    "wrench": "the wrench applied to the vehicle after faults: thrust [N], torque [N m]",
    "estimates": "the adaptive estimates (_hat) beside their true values (_true)",
    "mpc": "the outer loop's solve: outer = 1 on the steps it ran, success, iterations, time [ms], cost",
    "other": "telemetry columns of no other group",
}


def _claims(name: str, prefixes: tuple[str, ...]) -> bool:
    return any(name == p or (p.endswith("_") and name.startswith(p)) for p in prefixes)


def column_groups() -> list[tuple[str, str, tuple[str, ...]]]:
    """(topic, schema title, columns) for every JSON-schema channel; each column is in exactly one."""
    left = list(COLUMNS)
    groups = []
    for suffix, title, prefixes in _GROUPS:
        mine = tuple(c for c in left if _claims(c, prefixes))
        left = [c for c in left if c not in mine]
        groups.append((f"/quadftc/{suffix}", title, mine))
    if left:
        groups.append(("/quadftc/other", "quadftc.Other", tuple(left)))
    return groups


def _group_schema(topic: str, title: str, columns: tuple[str, ...]) -> bytes:
    cell = {"type": ["number", "string", "null"]}
    schema = {
        "title": title,
        "description": _GROUP_DOC[topic.rsplit("/", 1)[1]] + " (null: no value)",
        "type": "object",
        "properties": {c: cell for c in columns},
    }
    return foxglove.schema_bytes(schema)


def _cell(x: float) -> float | str | None:
    if math.isfinite(x):
        return x
    if math.isnan(x):
        return None
    return "Infinity" if x > 0 else "-Infinity"


def _ns(t: float) -> int:
    return round(t * 1e9)


class _Channels:
    """The writer with its channels registered: topic -> channel id."""

    def __init__(self, writer: Writer):
        self.writer = writer
        self.ids: dict[str, int] = {}
        self.sequence = 0

    def add(self, topic: str, schema_name: str, schema: bytes) -> None:
        schema_id = self.writer.register_schema(name=schema_name, encoding="jsonschema", data=schema)
        self.ids[topic] = self.writer.register_channel(topic=topic, message_encoding="json", schema_id=schema_id)

    def put(self, topic: str, ns: int, message: Any) -> None:
        self.put_text(topic, ns, json.dumps(message, allow_nan=False, separators=(",", ":")))

    def put_text(self, topic: str, ns: int, text: str) -> None:
        self.sequence += 1
        self.writer.add_message(
            self.ids[topic], log_time=ns, data=text.encode(), publish_time=ns, sequence=self.sequence
        )


def write_mcap(log: RunLog, out: IO[bytes]) -> None:
    """The run as MCAP into the binary stream `out` (zstd-compressed chunks, with a summary index)."""
    writer = Writer(out, compression=CompressionType.ZSTD)
    writer.start(profile="", library=f"quadftc {quadftc.__version__}")
    ch = _Channels(writer)
    for topic, schema in (
        ("/vehicle/pose", foxglove.POSE_IN_FRAME),
        ("/tf", foxglove.FRAME_TRANSFORM),
        ("/vehicle/path", foxglove.SCENE_UPDATE),
        ("/reference/path", foxglove.SCENE_UPDATE),
        ("/events", foxglove.LOG),
    ):
        ch.add(topic, schema["title"], foxglove.schema_bytes(schema))
    groups = column_groups()
    for topic, title, columns in groups:
        ch.add(topic, title, _group_schema(topic, title, columns))

    rows = log.rows.tolist()
    times = [_ns(r[INDEX["t"]]) for r in rows]
    _reference_path(ch, rows, times)
    _vehicle(ch, log, rows, times)
    for topic, _, columns in groups:
        _group(ch, topic, columns, log.rows, times)
    for event in log.events:
        _event(ch, event)
    writer.add_metadata("run", log.metadata())
    writer.finish()


def _group(ch: _Channels, topic: str, columns: tuple[str, ...], rows: FloatArray, times: list[int]) -> None:
    """One message per step of the group's columns. A row of finite values is filled into a template
    (%r of a float is its shortest exact form, and valid JSON): a message each step, so speed counts."""
    block = rows[:, [INDEX[c] for c in columns]]
    finite: list[bool] = np.all(np.isfinite(block), axis=1).tolist()
    template = "{" + ",".join(f'"{c}":%r' for c in columns) + "}"
    for values, ns, plain in zip(block.tolist(), times, finite):
        if plain:
            ch.put_text(topic, ns, template % tuple(values))
        else:
            ch.put(topic, ns, {c: _cell(x) for c, x in zip(columns, values)})


def _finite(points: list[list[float]]) -> list[list[float]]:
    return [p for p in points if all(math.isfinite(x) for x in p)]


def _reference_path(ch: _Channels, rows: list[list[float]], times: list[int]) -> None:
    """The whole reference at the first step: it is known from the start."""
    if not rows:
        return
    pd = span("pd")
    points = _finite([r[pd] for r in rows])
    entity = foxglove.line_entity(times[0], WORLD, "reference", points, REFERENCE_RGBA)
    ch.put("/reference/path", times[0], {"entities": [entity]})


def _vehicle(ch: _Channels, log: RunLog, rows: list[list[float]], times: list[int]) -> None:
    """The vehicle's pose and frame at every step with a finite state; its path one strip per segment."""
    p, q = span("p"), span("q")
    wxyz = euler_zyx_to_wxyz(log.rows[:, q]).tolist() if rows else []
    for r, ns, quat in zip(rows, times, wxyz):
        position = r[p]
        if not all(math.isfinite(x) for x in position + quat):
            continue
        stamp = foxglove.stamp(ns)
        pose = {"position": foxglove.vector3(position), "orientation": foxglove.quaternion(quat)}
        ch.put("/vehicle/pose", ns, {"timestamp": stamp, "frame_id": WORLD, "pose": pose})
        ch.put(
            "/tf",
            ns,
            {
                "timestamp": stamp,
                "parent_frame_id": WORLD,
                "child_frame_id": BODY,
                "translation": pose["position"],
                "rotation": pose["orientation"],
            },
        )
    for first in range(0, len(rows), PATH_SEGMENT_STEPS):
        last = min(first + PATH_SEGMENT_STEPS, len(rows) - 1)  # each strip starts where the one before ended
        points = _finite([r[p] for r in rows[first : last + 1]])
        if len(points) < 2:
            continue
        entity = foxglove.line_entity(times[last], WORLD, f"path-{first // PATH_SEGMENT_STEPS}", points, VEHICLE_RGBA)
        ch.put("/vehicle/path", times[last], {"entities": [entity]})


def _event(ch: _Channels, event: dict[str, Any]) -> None:
    ns = _ns(float(event["t"]))
    kind = str(event["kind"])
    level = foxglove.LOG_ERROR if kind.endswith("_failed") else foxglove.LOG_WARNING
    text = event.get("description") or f"{kind} {json.dumps(event.get('params') or {})}"
    message = {
        "timestamp": foxglove.stamp(ns),
        "level": level,
        "message": f"k={int(event['k'])}: {text}",
        "name": f"quadftc/{event.get('source') or 'run'}",
        "file": "",
        "line": 0,
    }
    ch.put("/events", ns, message)
