"""Encoding and decoding of quadftc's messages on Zenoh (schema v1): fixed-size little-endian
binary records for the high-rate samples, UTF-8 JSON for the rest. Layouts: docs/wire.md.

Decoding never raises anything but CodecError, whose `reason` (a Reject) is what a RejectCounter
counts; a receiver counts and drops a bad sample and carries on.
"""

from __future__ import annotations

import dataclasses
import json
import math
import struct
import threading
from collections.abc import Mapping
from enum import Enum
from typing import TYPE_CHECKING, Any, NoReturn

import numpy as np
from pydantic import ValidationError

from quadftc.bus.messages import (
    Estimates,
    Event,
    FaultCommand,
    Phase,
    PlantInfo,
    RotorCommand,
    RunReply,
    RunRequest,
    SafetyPolicy,
    Status,
)
from quadftc.plant.interface import Faults, InitialState, PlantState
from quadftc.plant.mapping import INITIAL_STATE
from quadftc.sim.scenario import VehicleSpec
from quadftc.types import FloatArray

if TYPE_CHECKING:  # imported where used: quadftc.control loads CasADi, which a plant process does not need
    from quadftc.control.outer import OuterSample

MAGIC = b"QFTC"
VERSION = 1
HEADER = struct.Struct("<4sBBHQd")  # magic, schema, version, flags, k, t
assert HEADER.size == 24


class Schema(int, Enum):
    STATE = 1
    COMMAND = 2
    OUTER = 3
    ESTIMATES = 4


# Zenoh encodings (strings, so this module stays importable without zenoh).
OCTET = "application/octet-stream"
ENCODING = {
    Schema.STATE: f"{OCTET};quadftc.state.v1",
    Schema.COMMAND: f"{OCTET};quadftc.cmd.v1",
    Schema.OUTER: f"{OCTET};quadftc.outer.v1",
    Schema.ESTIMATES: f"{OCTET};quadftc.est.v1",
}
JSON_ENCODING = {
    "fault": "application/json;quadftc.fault.v1",
    "event": "application/json;quadftc.event.v1",
    "status": "application/json;quadftc.status.v1",
    "run-request": "application/json;quadftc.run-request.v1",
    "run-reply": "application/json;quadftc.run-reply.v1",
    "plant-info": "application/json;quadftc.plant-info.v1",
}

_STATE_N = 25
_CMD_N = 4
_EST_N = 10
_OUTER_F = struct.Struct("<11dB3xIdd")  # q_r, u_T, sigma_p, sigma_p0, s_p | flags, pad, iterations, solve_ms, cost
SIZE = {
    Schema.STATE: HEADER.size + 8 * _STATE_N,
    Schema.COMMAND: HEADER.size + 8 * _CMD_N,
    Schema.OUTER: HEADER.size + _OUTER_F.size,
    Schema.ESTIMATES: HEADER.size + 8 * _EST_N,
}
assert SIZE == {Schema.STATE: 224, Schema.COMMAND: 56, Schema.OUTER: 136, Schema.ESTIMATES: 104}

# What a decoder reads: a sample's payload as bytes, or a (mutable) buffer over them.
Wire = bytes | bytearray | memoryview
# A decoded JSON object: its values are whatever the sender put there until a reader checks them.
JsonObject = dict[str, Any]

_F_SUCCESS, _F_FALLBACK, _F_RELAXED, _F_RETRIED = 1, 2, 4, 8
_F_KNOWN = _F_SUCCESS | _F_FALLBACK | _F_RELAXED | _F_RETRIED


class Reject(str, Enum):
    """Why a sample was dropped."""

    size = "bad_size"
    magic = "bad_magic"
    schema = "bad_schema"  # another record type than the key carries
    version = "bad_version"
    non_finite = "non_finite"  # NaN/inf where not allowed
    value = "bad_value"  # a field out of its domain or of the wrong type
    json = "bad_json"
    duplicate = "duplicate"  # k equal to the last accepted one
    out_of_order = "out_of_order"  # k older than the last accepted one
    future = "future"  # k ahead of what the lock-step expects
    kind = "bad_kind"  # a DELETE sample where a PUT is expected


class CodecError(ValueError):
    """A sample that cannot be decoded: `reason` says why (a Reject), `detail` what was seen."""

    def __init__(self, reason: Reject, detail: str = ""):
        self.reason = reason
        self.detail = detail
        super().__init__(f"{reason.value}: {detail}" if detail else reason.value)


class RejectCounter:
    """Thread-safe counts of dropped samples by reason (Zenoh callbacks count from their threads)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._counts: dict[Reject, int] = {}
        self.last: CodecError | None = None

    def add(self, error: CodecError | Reject) -> None:
        reason = error.reason if isinstance(error, CodecError) else Reject(error)
        with self._lock:
            self._counts[reason] = self._counts.get(reason, 0) + 1
            if isinstance(error, CodecError):
                self.last = error

    def __getitem__(self, reason: Reject) -> int:
        with self._lock:
            return self._counts.get(Reject(reason), 0)

    @property
    def total(self) -> int:
        with self._lock:
            return sum(self._counts.values())

    def as_dict(self) -> dict[str, int]:
        """{reason value: count}, only reasons that occurred (for status JSON)."""
        with self._lock:
            return {r.value: n for r, n in sorted(self._counts.items(), key=lambda item: item[0].value)}


class SequenceGuard:
    """Accepts strictly increasing k; counts a repeat as duplicate and an older k as out_of_order."""

    def __init__(self, counter: RejectCounter):
        self.counter = counter
        self.last: int | None = None

    def accept(self, k: int) -> bool:
        if self.last is not None and k <= self.last:
            self.counter.add(Reject.duplicate if k == self.last else Reject.out_of_order)
            return False
        self.last = k
        return True


# ---------------------------------------------------------------------------------- binary ----


def _header(buf: Wire, schema: Schema) -> tuple[int, float]:
    n = len(buf)
    if n < HEADER.size:
        raise CodecError(Reject.size, f"{n} bytes, shorter than the {HEADER.size}-byte header")
    magic, sid, version, _flags, k, t = HEADER.unpack_from(buf, 0)
    if magic != MAGIC:
        raise CodecError(Reject.magic, f"magic {magic!r}")
    if version != VERSION:
        raise CodecError(Reject.version, f"version {version}, this reader speaks {VERSION}")
    if sid != schema:
        raise CodecError(Reject.schema, f"schema id {sid}, expected {int(schema)} ({schema.name.lower()})")
    if n != SIZE[schema]:
        raise CodecError(Reject.size, f"{n} bytes, a v{VERSION} {schema.name.lower()} record has {SIZE[schema]}")
    if not math.isfinite(t):
        raise CodecError(Reject.non_finite, f"t = {t}")
    return k, t


def _pack_header(schema: Schema, k: int, t: float) -> bytes:
    if k < 0:
        raise ValueError(f"k must be >= 0, got {k}")
    return HEADER.pack(MAGIC, schema, VERSION, 0, k, t)


def _body(buf: Wire, n: int) -> FloatArray:
    return np.frombuffer(buf, dtype="<f8", count=n, offset=HEADER.size)


# Checks on Python floats: for these short vectors, math.isfinite over a list avoids the array
# creation that np.isfinite(...).all() pays on every sample.
def _require_finite(values: list[float], what: str) -> None:
    if not all(map(math.isfinite, values)):
        raise CodecError(Reject.non_finite, f"{what} = {values}")


def _no_inf(values: list[float], what: str) -> None:
    if any(map(math.isinf, values)):
        raise CodecError(Reject.non_finite, f"{what} has an infinity")


def encode_state(s: PlantState) -> bytes:
    body = np.concatenate(
        (
            s.p,
            s.v,
            s.q,
            s.omega,
            (s.thrust,),
            s.torque,
            (s.sigma_T,),
            s.sigma_tau,
            (s.sigma_T0,),
            s.sigma_tau0,
            (s.mass,),
        ),
        dtype="<f8",
    )
    if body.shape != (_STATE_N,):
        raise ValueError(f"PlantState vectors have the wrong shapes ({body.shape[0]} values, expected {_STATE_N})")
    return _pack_header(Schema.STATE, int(s.k), float(s.t)) + body.tobytes()


def decode_state(buf: Wire) -> PlantState:
    """PlantState from a schema-1 record. Its arrays are read-only views of `buf`."""
    k, t = _header(buf, Schema.STATE)
    b = _body(buf, _STATE_N)
    f = b.tolist()
    _require_finite(f[:12], "p, v, q, omega")
    _no_inf(f[12:], "applied wrench / fault parameters / mass")
    return PlantState(
        k=k,
        t=t,
        p=b[0:3],
        v=b[3:6],
        q=b[6:9],
        omega=b[9:12],
        thrust=f[12],
        torque=b[13:16],
        sigma_T=f[16],
        sigma_tau=b[17:20],
        sigma_T0=f[20],
        sigma_tau0=b[21:24],
        mass=f[24],
    )


def encode_command(c: RotorCommand) -> bytes:
    return _pack_header(Schema.COMMAND, int(c.k), float(c.t)) + np.ascontiguousarray(c.rotors, dtype="<f8").tobytes()


def decode_command(buf: Wire) -> RotorCommand:
    k, t = _header(buf, Schema.COMMAND)
    b = _body(buf, _CMD_N)
    _require_finite(b.tolist(), "T1..T4")
    return RotorCommand(k=k, t=t, rotors=b)


def encode_outer(o: OuterSample) -> bytes:
    """The wire part of the controller's outer sample (schema 3 in docs/wire.md)."""
    st = o.stats
    flags = (
        (_F_SUCCESS * bool(st.success))
        | (_F_FALLBACK * bool(st.fallback))
        | (_F_RELAXED * bool(st.relaxed))
        | (_F_RETRIED * bool(st.retried))
    )
    iterations = int(st.iterations)
    if not 0 <= iterations < 2**32:
        raise ValueError(f"iterations out of u32 range: {iterations}")
    vec = np.concatenate((o.q_r, (o.u_T, o.sigma_p), o.sigma_p0, o.s_p), dtype=float)
    if vec.shape != (11,):
        raise ValueError(f"outer sample vectors have the wrong shapes ({vec.shape[0]} values, expected 11)")
    return _pack_header(Schema.OUTER, int(o.k), float(o.t)) + _OUTER_F.pack(
        *vec.tolist(), flags, iterations, float(st.solve_ms), float(st.cost)
    )


def decode_outer(buf: Wire) -> OuterSample:
    """The outer sample of a schema-3 record; the fields the wire does not carry get their
    documented defaults (OuterSample, MPCStats)."""
    from quadftc.control.mpc import MPCStats
    from quadftc.control.outer import OuterSample

    k, t = _header(buf, Schema.OUTER)
    *f, flags, iterations, solve_ms, cost = _OUTER_F.unpack_from(buf, HEADER.size)
    _require_finite(f, "q_r, u_T, sigma_p, sigma_p0, s_p")
    values = np.array(f, dtype=float)
    if not math.isfinite(solve_ms) or math.isinf(cost):
        raise CodecError(Reject.non_finite, f"solve_ms = {solve_ms}, cost = {cost}")
    if flags & ~_F_KNOWN:
        raise CodecError(Reject.value, f"unknown solve flags 0x{flags:02x}")
    stats = MPCStats(
        success=bool(flags & _F_SUCCESS),
        iterations=iterations,
        solve_ms=solve_ms,
        fallback=bool(flags & _F_FALLBACK),
        relaxed=bool(flags & _F_RELAXED),
        cost=cost,
        retried=bool(flags & _F_RETRIED),
    )
    return OuterSample(
        k=k,
        t=t,
        q_r=values[0:3],
        u_T=float(values[3]),
        sigma_p=float(values[4]),
        sigma_p0=values[5:8],
        s_p=values[8:11],
        stats=stats,
    )


def encode_estimates(e: Estimates) -> bytes:
    body = np.concatenate(((e.sigma_p,), e.sigma_p0, e.sigma_q, e.sigma_q0), dtype="<f8")
    return _pack_header(Schema.ESTIMATES, int(e.k), float(e.t)) + body.tobytes()


def decode_estimates(buf: Wire) -> Estimates:
    k, t = _header(buf, Schema.ESTIMATES)
    b = _body(buf, _EST_N)
    f = b.tolist()
    _require_finite(f, "estimates")
    return Estimates(k=k, t=t, sigma_p=f[0], sigma_p0=b[1:4], sigma_q=b[4:7], sigma_q0=b[7:10])


# ------------------------------------------------------------------------------------ JSON ----


def _dumps(obj: Mapping[str, Any]) -> bytes:
    try:
        return json.dumps(obj, allow_nan=False, separators=(",", ":")).encode()
    except ValueError as exc:  # NaN/inf in a field
        raise ValueError(f"JSON messages carry finite numbers only: {exc}") from None


def _message(schema: str, **fields: Any) -> bytes:
    """A JSON message: the envelope every reader checks first (see _loads), then its fields."""
    return _dumps({"schema": schema, "version": VERSION, **fields})


def _report(schema: str, report: Event | Status, **fields: Any) -> bytes:
    """An event or a status: what a participant reports at step k, then the report's own fields."""
    return _message(schema, k=int(report.k), t=float(report.t), source=report.source, **fields)


def _reject_constant(name: str) -> NoReturn:
    raise CodecError(Reject.non_finite, f"JSON constant {name}")


def _loads(buf: Wire, schema: str) -> JsonObject:
    try:
        obj = json.loads(bytes(buf).decode("utf-8"), parse_constant=_reject_constant)
    except CodecError:
        raise
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CodecError(Reject.json, str(exc)) from None
    except RecursionError:  # nesting deeper than the parser's recursion limit
        raise CodecError(Reject.json, "JSON nested too deeply") from None
    except ValueError as exc:  # e.g. an integer literal past Python's digit limit
        raise CodecError(Reject.json, str(exc)[:200]) from None
    if not isinstance(obj, dict):
        raise CodecError(Reject.json, f"a JSON object expected, got {type(obj).__name__}")
    if obj.get("schema") != schema:
        raise CodecError(Reject.schema, f"schema {obj.get('schema')!r}, expected {schema!r}")
    if obj.get("version") != VERSION:
        raise CodecError(Reject.version, f"version {obj.get('version')!r}, this reader speaks {VERSION}")
    return obj


def _int(obj: Mapping[str, Any], name: str, minimum: int = 0) -> int:
    v = obj.get(name)
    if isinstance(v, bool) or not isinstance(v, int) or v < minimum:
        raise CodecError(Reject.value, f"{name} must be an integer >= {minimum}, got {_short(v)}")
    return v


def _float(v: object) -> float | None:
    """v as a finite float, or None (bools, non-numbers, NaN/inf, integers past the float range)."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return None
    try:
        x = float(v)
    except OverflowError:
        return None
    return x if math.isfinite(x) else None


def _num(obj: Mapping[str, Any], name: str, default: float | None = None) -> float:
    v = obj.get(name, default)
    x = _float(v)
    if x is None:
        raise CodecError(Reject.value, f"{name} must be a finite number, got {_short(v)}")
    return x


def _vec(obj: Mapping[str, Any], name: str, n: int, default: list[float] | None = None) -> FloatArray:
    v = obj.get(name, default)
    if (
        not isinstance(v, (list, tuple))
        or len(v) != n
        or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v)
    ):
        raise CodecError(Reject.value, f"{name} must be a list of {n} numbers, got {_short(v)}")
    values = [_float(x) for x in v]
    if None in values:
        raise CodecError(Reject.non_finite, f"{name} = {_short(v)}")
    return np.array(values, dtype=float)


def _short(v: object) -> str:
    """repr(v), cut: a reject's detail must stay small whatever a sender put in the field."""
    text = repr(v)
    return text if len(text) <= 200 else text[:200] + "..."


def _str(obj: Mapping[str, Any], name: str) -> str:
    v = obj.get(name)
    if not isinstance(v, str) or not v:
        raise CodecError(Reject.value, f"{name} must be a non-empty string, got {_short(v)}")
    return v


def _map(obj: Mapping[str, Any], name: str) -> JsonObject:
    v = obj.get(name, {})
    if not isinstance(v, dict):
        raise CodecError(Reject.value, f"{name} must be a JSON object, got {_short(v)}")
    return v


def faults_to_json(f: Faults) -> JsonObject:
    return {
        "effectiveness": np.asarray(f.effectiveness, float).tolist(),
        "bias": np.asarray(f.bias, float).tolist(),
        "sigma_T": float(f.sigma_T),
        "sigma_tau": np.asarray(f.sigma_tau, float).tolist(),
        "sigma_T0": float(f.sigma_T0),
        "sigma_tau0": np.asarray(f.sigma_tau0, float).tolist(),
        "wind": np.asarray(f.wind, float).tolist(),
        "mass_rate": float(f.mass_rate),
    }


_FAULT_FIELDS = {"effectiveness", "bias", "sigma_T", "sigma_tau", "sigma_T0", "sigma_tau0", "wind", "mass_rate"}


def faults_from_json(obj: object) -> Faults:
    if not isinstance(obj, dict):
        raise CodecError(Reject.value, f"faults must be a JSON object, got {_short(obj)}")
    unknown = set(obj) - _FAULT_FIELDS
    if unknown:
        raise CodecError(Reject.value, f"unknown fault fields {sorted(unknown)}")
    d = faults_to_json(Faults())
    return Faults(
        effectiveness=_vec(obj, "effectiveness", 4, d["effectiveness"]),
        bias=_vec(obj, "bias", 4, d["bias"]),
        sigma_T=_num(obj, "sigma_T", d["sigma_T"]),
        sigma_tau=_vec(obj, "sigma_tau", 3, d["sigma_tau"]),
        sigma_T0=_num(obj, "sigma_T0", d["sigma_T0"]),
        sigma_tau0=_vec(obj, "sigma_tau0", 3, d["sigma_tau0"]),
        wind=_vec(obj, "wind", 3, d["wind"]),
        mass_rate=_num(obj, "mass_rate", d["mass_rate"]),
    )


def _fault_obj(c: FaultCommand) -> JsonObject:
    return {"at_k": int(c.at_k), "faults": faults_to_json(c.faults)}


def _fault_from(obj: object) -> FaultCommand:
    if not isinstance(obj, dict):
        raise CodecError(Reject.value, f"a fault command must be a JSON object, got {_short(obj)}")
    return FaultCommand(at_k=_int(obj, "at_k"), faults=faults_from_json(obj.get("faults", {})))


def encode_fault(c: FaultCommand) -> bytes:
    return _message("quadftc.fault", **_fault_obj(c))


def decode_fault(buf: Wire) -> FaultCommand:
    return _fault_from(_loads(buf, "quadftc.fault"))


def encode_event(e: Event) -> bytes:
    return _report("quadftc.event", e, kind=e.kind, detail=dict(e.detail))


def decode_event(buf: Wire) -> Event:
    obj = _loads(buf, "quadftc.event")
    return Event(
        k=_int(obj, "k"),
        t=_num(obj, "t"),
        source=_str(obj, "source"),
        kind=_str(obj, "kind"),
        detail=_map(obj, "detail"),
    )


def encode_status(s: Status) -> bytes:
    return _report("quadftc.status", s, phase=s.phase.value, stats=dict(s.stats), rejects=dict(s.rejects))


def decode_status(buf: Wire) -> Status:
    obj = _loads(buf, "quadftc.status")
    try:
        phase = Phase(obj.get("phase"))
    except (ValueError, TypeError):
        raise CodecError(Reject.value, f"phase {obj.get('phase')!r}") from None
    return Status(
        k=_int(obj, "k"),
        t=_num(obj, "t"),
        source=_str(obj, "source"),
        phase=phase,
        stats=_map(obj, "stats"),
        rejects=_map(obj, "rejects"),
    )


def encode_run_request(r: RunRequest) -> bytes:
    i = r.initial
    return _message(
        "quadftc.run-request",
        run_id=r.run_id,
        dt=r.dt,
        n_steps=r.n_steps,
        initial={name: np.asarray(getattr(i, name), float).tolist() for name in ("p", "v", "q", "omega")},
        speed=r.speed,
        realtime=r.realtime,
        watchdog_s=r.watchdog_s,
        safety=r.safety.value,
        faults=[_fault_obj(f) for f in r.faults],
        status_every=r.status_every,
        start_timeout_s=r.start_timeout_s,
    )


def decode_run_request(buf: Wire) -> RunRequest:
    obj = _loads(buf, "quadftc.run-request")
    init = _map(obj, "initial")
    faults = obj.get("faults", [])
    if not isinstance(faults, list):
        raise CodecError(Reject.value, f"faults must be a list, got {_short(faults)}")
    speed = obj.get("speed")
    status_every = _int(obj, "status_every", 1) if "status_every" in obj else 50
    realtime = obj.get("realtime", False)
    if not isinstance(realtime, bool):
        raise CodecError(Reject.value, f"realtime must be true or false, got {_short(realtime)}")
    try:
        return RunRequest(
            run_id=_str(obj, "run_id"),
            dt=_num(obj, "dt"),
            n_steps=_int(obj, "n_steps", 1),
            initial=InitialState(**{n: _vec(init, n, 3, [0.0, 0.0, 0.0]) for n in ("p", "v", "q", "omega")}),
            speed=None if speed is None else _num(obj, "speed"),
            realtime=realtime,
            watchdog_s=_num(obj, "watchdog_s", 1.0),
            safety=SafetyPolicy(obj.get("safety", "hover")),
            faults=tuple(_fault_from(f) for f in faults),
            status_every=status_every,
            start_timeout_s=_num(obj, "start_timeout_s", 5.0),
        )
    except CodecError:
        raise
    except (ValueError, TypeError) as exc:  # the RunRequest's own checks
        raise CodecError(Reject.value, str(exc)) from None


def encode_run_reply(r: RunReply) -> bytes:
    return _message("quadftc.run-reply", run_id=r.run_id, accepted=r.accepted, plant=r.plant, reason=r.reason)


def decode_run_reply(buf: Wire) -> RunReply:
    obj = _loads(buf, "quadftc.run-reply")
    accepted = obj.get("accepted")
    if not isinstance(accepted, bool):
        raise CodecError(Reject.value, f"accepted must be true or false, got {_short(accepted)}")
    reason = obj.get("reason", "")
    return RunReply(
        run_id=_str(obj, "run_id"),
        accepted=accepted,
        plant=_str(obj, "plant"),
        reason=reason if isinstance(reason, str) else str(reason),
    )


def encode_plant_info(info: PlantInfo) -> bytes:
    return _message(
        "quadftc.plant-info",
        plant=info.plant,
        vehicle=info.vehicle.model_dump(mode="json"),
        missing_inputs=list(info.missing_inputs),
        missing_initial=list(info.missing_initial),
    )


def decode_plant_info(buf: Wire) -> PlantInfo:
    obj = _loads(buf, "quadftc.plant-info")
    known = {"missing_inputs": {f.name for f in dataclasses.fields(Faults)}, "missing_initial": set(INITIAL_STATE)}
    lists: dict[str, tuple[str, ...]] = {}
    for name, allowed in known.items():
        value = obj.get(name, [])
        if not isinstance(value, list) or not all(isinstance(v, str) and v in allowed for v in value):
            raise CodecError(
                Reject.value, f"{name} must be a list of {', '.join(sorted(allowed))}, got {_short(value)}"
            )
        lists[name] = tuple(value)
    try:
        vehicle = VehicleSpec.model_validate(_map(obj, "vehicle"))
    except ValidationError as exc:
        raise CodecError(Reject.value, f"vehicle: {exc.errors()[0]['msg']}") from None
    return PlantInfo(plant=_str(obj, "plant"), vehicle=vehicle, **lists)
