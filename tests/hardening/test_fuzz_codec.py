"""Fuzzing the wire decoders (quadftc.bus.codec): any bytes give either a decoded message or a
CodecError, never another exception (a receiver counts and drops a CodecError; anything else
would kill the Zenoh callback or the loop that decodes), and valid messages round-trip.

The strategies aim past the first checks too: binary records with a valid header and a random
body, and valid JSON envelopes whose fields are replaced by arbitrary JSON values.
"""

from __future__ import annotations

import json
import math
import struct

import numpy as np
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from quadftc.bus import codec
from quadftc.bus.codec import CodecError
from quadftc.bus.messages import Event, FaultCommand, RunReply, RunRequest, Status
from quadftc.plant.interface import Faults, InitialState

BINARY = {
    codec.Schema.STATE: codec.decode_state,
    codec.Schema.COMMAND: codec.decode_command,
    codec.Schema.OUTER: codec.decode_outer,
    codec.Schema.ESTIMATES: codec.decode_estimates,
}
JSON_DECODERS = {
    "quadftc.fault": codec.decode_fault,
    "quadftc.event": codec.decode_event,
    "quadftc.status": codec.decode_status,
    "quadftc.run-request": codec.decode_run_request,
    "quadftc.run-reply": codec.decode_run_reply,
}
DECODERS = [*BINARY.values(), *JSON_DECODERS.values()]

FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def decodes_or_codec_error(decode, buf):
    """The decoded message, or None for a CodecError; any other exception fails the test."""
    try:
        return decode(buf)
    except CodecError as exc:
        assert isinstance(exc.reason, codec.Reject)
        return None


# -- any bytes -----------------------------------------------------------------------------------


@FUZZ
@given(buf=st.binary(max_size=400))
@example(buf=b"[" * 50_000 + b"]" * 50_000)  # nesting deeper than the JSON parser's recursion limit
@example(buf=b'{"schema": "quadftc.event", "version": 1, "k": ' + b"9" * 5000 + b"}")  # > int digit limit
@example(buf=b"\xef\xbb\xbf{}")  # a UTF-8 byte-order mark
def test_any_bytes_decode_or_are_a_codec_error(buf):
    for decode in DECODERS:
        decodes_or_codec_error(decode, buf)


@FUZZ
@given(
    schema=st.sampled_from(list(BINARY)),
    flags=st.integers(0, 2**16 - 1),
    k=st.integers(0, 2**64 - 1),
    t=st.floats(allow_nan=True, allow_infinity=True),
    data=st.data(),
)
def test_binary_records_with_a_valid_header_and_any_body(schema, flags, k, t, data):
    body = data.draw(st.binary(min_size=codec.SIZE[schema] - 24, max_size=codec.SIZE[schema] - 24))
    buf = codec.HEADER.pack(codec.MAGIC, schema, codec.VERSION, flags, k, t) + body
    msg = decodes_or_codec_error(BINARY[schema], buf)
    if msg is not None:  # what was accepted has the documented properties
        assert msg.k == k and math.isfinite(msg.t)


# -- JSON: valid envelopes, arbitrary fields --------------------------------------------------------

json_scalars = (
    st.none()
    | st.booleans()
    | st.integers()
    | st.integers(-(10**400), 10**400)
    | st.floats(allow_nan=False, allow_infinity=False)
    | st.text(max_size=20)
)
json_values = st.recursive(
    json_scalars,
    lambda inner: st.lists(inner, max_size=5) | st.dictionaries(st.text(max_size=10), inner, max_size=5),
    max_leaves=20,
)

VALID = {
    "quadftc.fault": json.loads(codec.encode_fault(FaultCommand(at_k=3, faults=Faults(bias=np.array([1.0, 0, 0, 1]))))),
    "quadftc.event": json.loads(
        codec.encode_event(Event(k=3, t=0.06, source="plant", kind="watchdog", detail={"a": 1}))
    ),
    "quadftc.status": json.loads(
        codec.encode_status(Status(k=50, t=1.0, source="plant", phase="running", stats={"steps": 50}, rejects={}))
    ),
    "quadftc.run-request": json.loads(
        codec.encode_run_request(
            RunRequest(
                run_id="r1",
                dt=0.02,
                n_steps=10,
                initial=InitialState(p=np.array([1.0, 2.0, 3.0])),
                speed=1.0,
                realtime=True,
                faults=(FaultCommand(at_k=5, faults=Faults()),),
            )
        )
    ),
    "quadftc.run-reply": json.loads(
        codec.encode_run_reply(RunReply(run_id="r1", accepted=False, plant="quad", reason="busy"))
    ),
}
FIELDS = {schema: sorted(set(obj) - {"schema", "version"}) for schema, obj in VALID.items()}
NESTED = {
    "quadftc.fault": ("faults", sorted(VALID["quadftc.fault"]["faults"])),
    "quadftc.run-request": ("initial", ["p", "v", "q", "omega"]),
}


@FUZZ
@given(schema=st.sampled_from(sorted(VALID)), data=st.data())
def test_json_envelopes_with_arbitrary_fields(schema, data):
    obj = json.loads(json.dumps(VALID[schema]))
    for name in data.draw(st.lists(st.sampled_from(FIELDS[schema]), max_size=3, unique=True)):
        obj[name] = data.draw(json_values)
    if schema in NESTED and data.draw(st.booleans()):
        outer, inner_names = NESTED[schema]
        if isinstance(obj.get(outer), dict):
            obj[outer][data.draw(st.sampled_from(inner_names))] = data.draw(json_values)
    if schema == "quadftc.run-request" and data.draw(st.booleans()):
        obj["faults"] = data.draw(st.lists(json_values, max_size=3))
    decodes_or_codec_error(JSON_DECODERS[schema], json.dumps(obj).encode())


@FUZZ
@given(schema=st.sampled_from(sorted(VALID)), extra=st.dictionaries(st.text(max_size=10), json_values, max_size=4))
def test_json_envelopes_with_extra_fields(schema, extra):
    obj = {**extra, **VALID[schema]}
    decodes_or_codec_error(JSON_DECODERS[schema], json.dumps(obj).encode())


# -- round trips ------------------------------------------------------------------------------------

finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
vec = lambda n: st.lists(finite, min_size=n, max_size=n)  # noqa: E731
faults = st.builds(
    lambda e, b, sT, stau, sT0, stau0, w, mr: Faults(
        np.array(e), np.array(b), sT, np.array(stau), sT0, np.array(stau0), np.array(w), mr
    ),
    vec(4),
    vec(4),
    finite,
    vec(3),
    finite,
    vec(3),
    vec(3),
    finite,
)


def same_faults(a: Faults, b: Faults) -> bool:
    return codec.faults_to_json(a) == codec.faults_to_json(b)


@FUZZ
@given(at_k=st.integers(0, 2**63), f=faults)
def test_fault_commands_round_trip(at_k, f):
    back = codec.decode_fault(codec.encode_fault(FaultCommand(at_k=at_k, faults=f)))
    assert back.at_k == at_k and same_faults(back.faults, f)


@FUZZ
@given(
    k=st.integers(0, 2**63),
    t=finite,
    source=st.text(min_size=1, max_size=10),
    kind=st.text(min_size=1, max_size=10),
    detail=st.dictionaries(
        st.text(max_size=5), json_scalars.filter(lambda v: not isinstance(v, int) or abs(v) < 10**300), max_size=4
    ),
)
def test_events_round_trip(k, t, source, kind, detail):
    back = codec.decode_event(codec.encode_event(Event(k=k, t=t, source=source, kind=kind, detail=detail)))
    assert (back.k, back.t, back.source, back.kind, dict(back.detail)) == (k, t, source, kind, detail)


run_ids = st.text(alphabet="abcdefghijklmnopqrstuvwxyz0123456789_-", min_size=1, max_size=12)
positive = st.floats(min_value=1e-6, max_value=1e6, allow_nan=False)


@FUZZ
@given(
    run_id=run_ids,
    dt=positive,
    n=st.integers(1, 10**9),
    p=vec(3),
    speed=st.none() | positive,
    realtime=st.booleans(),
    watchdog=positive,
    every=st.integers(1, 10**6),
    at_ks=st.lists(st.integers(0, 10**9), max_size=3),
)
def test_run_requests_round_trip(run_id, dt, n, p, speed, realtime, watchdog, every, at_ks):
    realtime = realtime and speed is not None
    req = RunRequest(
        run_id=run_id,
        dt=dt,
        n_steps=n,
        initial=InitialState(p=np.array(p)),
        speed=speed,
        realtime=realtime,
        watchdog_s=watchdog,
        status_every=every,
        faults=tuple(FaultCommand(at_k=k, faults=Faults()) for k in at_ks),
    )
    back = codec.decode_run_request(codec.encode_run_request(req))
    assert codec.encode_run_request(back) == codec.encode_run_request(req)


@FUZZ
@given(k=st.integers(0, 2**64 - 1), rotors=vec(4))
def test_commands_round_trip_through_arbitrary_flags(k, rotors):
    from quadftc.bus.messages import RotorCommand

    buf = bytearray(codec.encode_command(RotorCommand(k=k, t=0.5, rotors=rotors)))
    struct.pack_into("<H", buf, 6, 0xBEEF)  # flags: readers ignore them
    back = codec.decode_command(bytes(buf))
    assert back.k == k and back.rotors.tolist() == rotors
