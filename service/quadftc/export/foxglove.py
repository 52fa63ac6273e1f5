"""Foxglove's well-known message types, as the JSON encoding carries them.

Foxglove recognises a channel by its schema's name (e.g. `foxglove.PoseInFrame`) and reads JSON
messages of that shape; the schemas below describe the fields this export writes, in Foxglove's
names and layout (a time as {sec, nsec}, quaternions as {x, y, z, w}, colours in 0..1). They are
built here from a few parts rather than kept as files, so each shape is written once.
"""

from __future__ import annotations

import json
from typing import Any

Schema = dict[str, Any]

# foxglove.Log levels
LOG_INFO, LOG_WARNING, LOG_ERROR = 2, 3, 4
# foxglove.LinePrimitive types
LINE_STRIP = 0


def _number() -> Schema:
    return {"type": "number"}


def _object(title: str, **properties: Schema) -> Schema:
    return {"title": title, "type": "object", "properties": properties}


def _time(title: str = "time") -> Schema:
    return _object(title, sec={"type": "integer", "minimum": 0}, nsec={"type": "integer", "minimum": 0})


def _vector3() -> Schema:
    return _object("foxglove.Vector3", x=_number(), y=_number(), z=_number())


def _quaternion() -> Schema:
    return _object("foxglove.Quaternion", x=_number(), y=_number(), z=_number(), w=_number())


def _pose() -> Schema:
    return _object("foxglove.Pose", position=_vector3(), orientation=_quaternion())


def _color() -> Schema:
    return _object("foxglove.Color", r=_number(), g=_number(), b=_number(), a=_number())


POSE_IN_FRAME = _object("foxglove.PoseInFrame", timestamp=_time(), frame_id={"type": "string"}, pose=_pose())
FRAME_TRANSFORM = _object(
    "foxglove.FrameTransform",
    timestamp=_time(),
    parent_frame_id={"type": "string"},
    child_frame_id={"type": "string"},
    translation=_vector3(),
    rotation=_quaternion(),
)
_LINE = _object(
    "foxglove.LinePrimitive",
    type={"type": "integer"},
    pose=_pose(),
    thickness=_number(),
    scale_invariant={"type": "boolean"},
    points={"type": "array", "items": _object("foxglove.Point3", x=_number(), y=_number(), z=_number())},
    color=_color(),
)
_ENTITY = _object(
    "foxglove.SceneEntity",
    timestamp=_time(),
    frame_id={"type": "string"},
    id={"type": "string"},
    lifetime=_time("duration"),
    frame_locked={"type": "boolean"},
    lines={"type": "array", "items": _LINE},
)
SCENE_UPDATE = _object("foxglove.SceneUpdate", entities={"type": "array", "items": _ENTITY})
LOG = _object(
    "foxglove.Log",
    timestamp=_time(),
    level={"type": "integer", "minimum": 0, "maximum": 5},
    message={"type": "string"},
    name={"type": "string"},
    file={"type": "string"},
    line={"type": "integer", "minimum": 0},
)


def schema_bytes(schema: Schema) -> bytes:
    return json.dumps(schema, separators=(",", ":")).encode()


def stamp(ns: int) -> dict[str, int]:
    sec, nsec = divmod(ns, 1_000_000_000)
    return {"sec": sec, "nsec": nsec}


def vector3(p: list[float]) -> dict[str, float]:
    return {"x": p[0], "y": p[1], "z": p[2]}


def quaternion(wxyz: list[float]) -> dict[str, float]:
    return {"x": wxyz[1], "y": wxyz[2], "z": wxyz[3], "w": wxyz[0]}


IDENTITY_POSE = {"position": vector3([0.0, 0.0, 0.0]), "orientation": quaternion([1.0, 0.0, 0.0, 0.0])}


def line_entity(ns: int, frame: str, entity_id: str, points: list[list[float]], rgba: tuple[float, ...]) -> dict:
    """A SceneEntity holding one line strip through `points`, kept until replaced (lifetime 0)."""
    r, g, b, a = rgba
    return {
        "timestamp": stamp(ns),
        "frame_id": frame,
        "id": entity_id,
        "lifetime": {"sec": 0, "nsec": 0},
        "frame_locked": False,
        "lines": [
            {
                "type": LINE_STRIP,
                "pose": IDENTITY_POSE,
                "thickness": 2.0,
                "scale_invariant": True,
                "points": [vector3(p) for p in points],
                "color": {"r": r, "g": g, "b": b, "a": a},
            }
        ],
    }
