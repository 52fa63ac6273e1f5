"""Key expressions and wire formats: round trips (bit for bit), documented offsets, rejects."""

from __future__ import annotations

import json
import math
import struct

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quadftc.bus import codec, keys
from quadftc.bus.codec import CodecError, Reject, RejectCounter, SequenceGuard
from quadftc.bus.messages import (
    Estimates,
    Event,
    FaultCommand,
    MPCStats,
    OuterSample,
    Phase,
    RotorCommand,
    RunReply,
    RunRequest,
    SafetyPolicy,
    Status,
)
from quadftc.plant.interface import Faults, InitialState, PlantState


def a_state(k=7, **kw) -> PlantState:
    base = dict(
        k=k,
        t=k * 0.02,
        p=np.array([1.0, -2.0, 3.5]),
        v=np.array([0.1, 0.2, -0.3]),
        q=np.array([0.01, -0.02, 0.3]),
        omega=np.array([0.5, -0.5, 0.05]),
        thrust=25.7,
        torque=np.array([0.1, -0.2, 0.0]),
        sigma_T=0.9,
        sigma_tau=np.full(3, 0.9),
        sigma_T0=2.0,
        sigma_tau0=np.zeros(3),
        mass=2.618,
    )
    base.update(kw)
    return PlantState(**base)


def an_outer(k=5) -> OuterSample:
    return OuterSample(
        k=k,
        t=k * 0.02,
        q_r=[0.1, -0.1, 0.0],
        u_T=25.0,
        sigma_p=2.6,
        sigma_p0=[0.0, 0.1, -0.1],
        s_p=[0.3, 0.2, 0.1],
        stats=MPCStats(True, 12, 1.25, False, True, 3.5, retried=True),
    )


# ------------------------------------------------------------------------------------ keys ----


def test_keys_are_under_the_versioned_prefix_one_namespace_per_run():
    assert keys.PREFIX == "quadftc/@v1"
    assert keys.state("r1") == "quadftc/@v1/r1/plant/state"
    assert keys.outer("r1") == "quadftc/@v1/r1/ctrl/outer"
    assert keys.cmd("r1") == "quadftc/@v1/r1/ctrl/cmd"
    assert [keys.est("r1"), keys.fault("r1"), keys.events("r1"), keys.status("r1")] == [
        "quadftc/@v1/r1/est",
        "quadftc/@v1/r1/fault",
        "quadftc/@v1/r1/events",
        "quadftc/@v1/r1/status",
    ]
    assert keys.plant_token("quad") == "quadftc/@v1/plants/quad"
    assert keys.plant_start("quad") == "quadftc/@v1/plants/quad/start"
    assert keys.plant_name_of(keys.plant_token("quad")) == "quad"


@pytest.mark.parametrize("bad", ["", "a/b", "*", "r$1", "r#", "a b", "@v2", "x?"])
def test_run_ids_and_plant_names_must_be_one_plain_chunk(bad):
    with pytest.raises(ValueError, match="chunk"):
        keys.state(bad)
    with pytest.raises(ValueError, match="chunk"):
        keys.plant_token(bad)


# ---------------------------------------------------------------------------------- binary ----


def test_state_round_trip_is_bitwise_and_keeps_nan_fields():
    s = a_state(thrust=float("nan"), torque=np.full(3, np.nan), mass=float("nan"))
    buf = codec.encode_state(s)
    assert len(buf) == 224 == codec.SIZE[codec.Schema.STATE]
    d = codec.decode_state(buf)
    assert (d.k, d.t) == (s.k, s.t)
    for name in ("p", "v", "q", "omega", "torque", "sigma_tau", "sigma_tau0"):
        assert np.asarray(getattr(d, name)).tobytes() == np.asarray(getattr(s, name), float).tobytes(), name
    assert math.isnan(d.thrust) and math.isnan(d.mass)
    assert d.sigma_T == 0.9 and d.sigma_T0 == 2.0


def test_binary_layouts_match_the_documented_offsets():
    buf = codec.encode_state(a_state())
    assert buf[:4] == b"QFTC" and buf[4] == 1 and buf[5] == 1 and struct.unpack_from("<H", buf, 6) == (0,)
    assert struct.unpack_from("<Qd", buf, 8) == (7, 7 * 0.02)
    assert struct.unpack_from("<3d", buf, 24) == (1.0, -2.0, 3.5)  # p
    assert struct.unpack_from("<3d", buf, 96) == (0.5, -0.5, 0.05)  # omega
    assert struct.unpack_from("<d", buf, 120) == (25.7,)  # thrust
    assert struct.unpack_from("<d", buf, 216) == (2.618,)  # mass, the last field
    cmd = codec.encode_command(RotorCommand(k=3, t=0.06, rotors=[1, 2, 3, 4]))
    assert len(cmd) == 56 and cmd[4] == 2 and struct.unpack_from("<4d", cmd, 24) == (1.0, 2.0, 3.0, 4.0)
    out = codec.encode_outer(an_outer())
    assert len(out) == 136 and out[4] == 3
    assert struct.unpack_from("<d", out, 48) == (25.0,)  # u_T
    assert out[112] == 0b1101  # success | relaxed | retried
    assert struct.unpack_from("<Idd", out, 116) == (12, 1.25, 3.5)
    est = codec.encode_estimates(
        Estimates(k=1, t=0.02, sigma_p=2.5, sigma_p0=[1, 2, 3], sigma_q=[4, 5, 6], sigma_q0=[7, 8, 9])
    )
    assert len(est) == 104 and est[4] == 4 and struct.unpack_from("<d3d", est, 24) == (2.5, 1.0, 2.0, 3.0)
    assert struct.unpack_from("<3d", est, 80) == (7.0, 8.0, 9.0)


def test_outer_command_estimates_round_trip():
    o = an_outer()
    d = codec.decode_outer(codec.encode_outer(o))
    assert d.k == o.k and d.t == o.t and d.u_T == o.u_T and d.sigma_p == o.sigma_p and d.stats == o.stats
    assert d.q_r.tobytes() == o.q_r.tobytes() and d.s_p.tobytes() == o.s_p.tobytes()
    nan_cost = OuterSample(k=0, t=0.0, q_r=[0, 0, 0], u_T=1.0, sigma_p=1.0, sigma_p0=[0, 0, 0], s_p=[0, 0, 0])
    assert math.isnan(codec.decode_outer(codec.encode_outer(nan_cost)).stats.cost)
    c = RotorCommand(k=9, t=0.18, rotors=[6.1, 6.2, 6.3, 6.4])
    dc = codec.decode_command(codec.encode_command(c))
    assert (dc.k, dc.t, dc.rotors.tobytes()) == (c.k, c.t, c.rotors.tobytes())
    e = Estimates(k=2, t=0.04, sigma_p=2.6, sigma_p0=[0.1, 0, 0], sigma_q=[0, 0.2, 0], sigma_q0=[0, 0, 0.3])
    de = codec.decode_estimates(codec.encode_estimates(e))
    assert de.sigma_p == e.sigma_p and de.sigma_q.tobytes() == e.sigma_q.tobytes()


finite = st.floats(allow_nan=False, allow_infinity=False, width=64)


@settings(max_examples=60, deadline=None)
@given(k=st.integers(0, 2**63), vals=st.lists(finite, min_size=25, max_size=25), t=finite)
def test_state_round_trip_property(k, vals, t):
    v = np.array(vals)
    s = PlantState(
        k=k,
        t=t,
        p=v[0:3],
        v=v[3:6],
        q=v[6:9],
        omega=v[9:12],
        thrust=v[12],
        torque=v[13:16],
        sigma_T=v[16],
        sigma_tau=v[17:20],
        sigma_T0=v[20],
        sigma_tau0=v[21:24],
        mass=v[24],
    )
    buf = codec.encode_state(s)
    assert codec.encode_state(codec.decode_state(buf)) == buf


@settings(max_examples=60, deadline=None)
@given(k=st.integers(0, 2**63), rotors=st.lists(finite, min_size=4, max_size=4), t=finite)
def test_command_round_trip_property(k, rotors, t):
    buf = codec.encode_command(RotorCommand(k=k, t=t, rotors=rotors))
    assert codec.encode_command(codec.decode_command(buf)) == buf


def _rejected(decode, buf) -> Reject:
    with pytest.raises(CodecError) as info:
        decode(buf)
    return info.value.reason


def test_malformed_binary_samples_are_typed_rejects():
    good = codec.encode_state(a_state())
    assert _rejected(codec.decode_state, good[:-8]) is Reject.size
    assert _rejected(codec.decode_state, good + b"\0" * 8) is Reject.size
    assert _rejected(codec.decode_state, good[:10]) is Reject.size
    assert _rejected(codec.decode_state, b"XFTC" + good[4:]) is Reject.magic
    assert _rejected(codec.decode_state, good[:5] + b"\x02" + good[6:]) is Reject.version
    assert _rejected(codec.decode_state, codec.encode_command(RotorCommand(0, 0.0, [1, 1, 1, 1]))) is Reject.schema
    nan_p = bytearray(good)
    struct.pack_into("<d", nan_p, 24, float("nan"))
    assert _rejected(codec.decode_state, bytes(nan_p)) is Reject.non_finite
    inf_torque = bytearray(good)
    struct.pack_into("<d", inf_torque, 128, float("inf"))
    assert _rejected(codec.decode_state, bytes(inf_torque)) is Reject.non_finite
    bad_t = bytearray(good)
    struct.pack_into("<d", bad_t, 16, float("nan"))
    assert _rejected(codec.decode_state, bytes(bad_t)) is Reject.non_finite
    cmd = bytearray(codec.encode_command(RotorCommand(0, 0.0, [1, 1, 1, 1])))
    struct.pack_into("<d", cmd, 40, float("-inf"))
    assert _rejected(codec.decode_command, bytes(cmd)) is Reject.non_finite
    out = bytearray(codec.encode_outer(an_outer()))
    out[112] |= 0x80
    assert _rejected(codec.decode_outer, bytes(out)) is Reject.value


def test_encoders_refuse_what_the_decoders_would_reject():
    with pytest.raises(ValueError):
        codec.encode_command(RotorCommand(k=-1, t=0.0, rotors=[0, 0, 0, 0]))
    with pytest.raises(ValueError):
        RotorCommand(k=0, t=0.0, rotors=[1, 2, 3])
    with pytest.raises(ValueError, match="finite"):
        codec.encode_event(Event(k=0, t=float("nan"), source="plant", kind="x"))


# ------------------------------------------------------------------------------------ JSON ----


def test_json_messages_round_trip():
    f = FaultCommand(at_k=750, faults=Faults(bias=np.array([1.0, 0, 0, 1.0]), sigma_T=0.9, sigma_tau=np.full(3, 0.9)))
    d = codec.decode_fault(codec.encode_fault(f))
    assert d.at_k == 750 and codec.faults_to_json(d.faults) == codec.faults_to_json(f.faults)
    partial = codec.decode_fault(
        json.dumps({"schema": "quadftc.fault", "version": 1, "at_k": 3, "faults": {"sigma_T": 0.5}}).encode()
    )
    assert partial.faults.sigma_T == 0.5 and partial.faults.bias.tolist() == [0.0] * 4
    ev = Event(k=3, t=0.06, source="plant", kind="watchdog", detail={"policy": "hover"})
    assert codec.decode_event(codec.encode_event(ev)) == ev
    stt = Status(k=50, t=1.0, source="plant", phase=Phase.running, stats={"steps": 50}, rejects={"bad_size": 1})
    dst = codec.decode_status(codec.encode_status(stt))
    assert (dst.k, dst.phase, dict(dst.stats), dict(dst.rejects)) == (50, Phase.running, {"steps": 50}, {"bad_size": 1})
    req = RunRequest(
        run_id="r9",
        dt=0.02,
        n_steps=100,
        initial=InitialState(p=np.array([1.0, 2.0, 3.0])),
        speed=5.0,
        realtime=True,
        watchdog_s=0.5,
        safety=SafetyPolicy.hold,
        faults=(f,),
        status_every=10,
    )
    dreq = codec.decode_run_request(codec.encode_run_request(req))
    assert (dreq.run_id, dreq.dt, dreq.n_steps, dreq.speed, dreq.realtime, dreq.watchdog_s, dreq.safety) == (
        "r9",
        0.02,
        100,
        5.0,
        True,
        0.5,
        SafetyPolicy.hold,
    )
    assert dreq.initial.p.tolist() == [1.0, 2.0, 3.0] and dreq.faults[0].at_k == 750 and dreq.status_every == 10
    rep = RunReply(run_id="r9", accepted=False, plant="quad", reason="busy")
    assert codec.decode_run_reply(codec.encode_run_reply(rep)) == rep


@pytest.mark.parametrize(
    "payload, reason",
    [
        (b"{not json", Reject.json),
        (b"\xff\xfe", Reject.json),
        (b"[1, 2]", Reject.json),
        (b'{"schema": "quadftc.event", "version": 1, "at_k": 1}', Reject.schema),
        (b'{"schema": "quadftc.fault", "version": 2, "at_k": 1}', Reject.version),
        (b'{"schema": "quadftc.fault", "version": 1, "at_k": -1}', Reject.value),
        (b'{"schema": "quadftc.fault", "version": 1, "at_k": true}', Reject.value),
        (b'{"schema": "quadftc.fault", "version": 1, "at_k": 1, "faults": {"bias": [1, 2]}}', Reject.value),
        (b'{"schema": "quadftc.fault", "version": 1, "at_k": 1, "faults": {"gremlins": 1}}', Reject.value),
        (b'{"schema": "quadftc.fault", "version": 1, "at_k": 1, "faults": {"sigma_T": NaN}}', Reject.non_finite),
        (
            b'{"schema": "quadftc.fault", "version": 1, "at_k": 1, "faults": {"wind": [Infinity, 0, 0]}}',
            Reject.non_finite,
        ),
    ],
)
def test_malformed_fault_commands_are_typed_rejects(payload, reason):
    assert _rejected(codec.decode_fault, payload) is reason


def test_bad_run_requests_are_rejected_with_the_reason():
    good = json.loads(codec.encode_run_request(RunRequest(run_id="r", dt=0.02, n_steps=10)))
    for change in (
        {"n_steps": 0},
        {"dt": -1},
        {"run_id": "a/b"},
        {"speed": 0},
        {"realtime": True},
        {"safety": "panic"},
        {"initial": {"p": [0, 0]}},
    ):
        with pytest.raises(CodecError) as info:
            codec.decode_run_request(json.dumps({**good, **change}).encode())
        assert info.value.reason in (Reject.value, Reject.non_finite), change


def test_reject_counter_and_sequence_guard_count_by_reason():
    counter = RejectCounter()
    for buf in (b"", b"x" * 224, codec.encode_state(a_state())[:-1]):
        try:
            codec.decode_state(buf)
        except CodecError as exc:
            counter.add(exc)
    guard = SequenceGuard(counter)
    assert [guard.accept(k) for k in (0, 1, 1, 0, 2, 5, 3)] == [True, True, False, False, True, True, False]
    assert counter.as_dict() == {"bad_magic": 1, "bad_size": 2, "duplicate": 1, "out_of_order": 2}
    assert counter.total == 6 and counter[Reject.size] == 2


def test_the_controllers_own_sample_goes_on_the_wire_as_it_is():
    from types import SimpleNamespace

    from quadftc.bus.lockstep import split_inner

    stats = MPCStats(True, 4, 2.0, True, False, 1.5, solver="fast", reason="x", contraction_active=True)
    theirs = OuterSample(10, 0.2, [0.1, 0.0, 0.0], 25.0, 2.6, np.zeros(3), np.ones(3), stats, pd=np.zeros(3))
    d = codec.decode_outer(codec.encode_outer(theirs))
    assert d.stats.fallback and not d.stats.retried and d.stats.iterations == 4 and d.u_T == 25.0
    # what the wire does not carry comes back as the documented defaults
    assert d.stats.solver == "" and d.stats.reason == "" and not d.stats.contraction_active
    assert np.isnan(d.pd).all() and np.isnan(d.e_p).all() and np.isnan(d.u_p).all()
    inner_sample = SimpleNamespace(rotors=np.array([6.0, 6.1, 6.2, 6.3]), u_T=25.0)
    cmd, est = split_inner(inner_sample, 11, 0.22)
    assert (cmd.k, cmd.t, cmd.rotors.tolist(), est) == (11, 0.22, [6.0, 6.1, 6.2, 6.3], None)


def test_plant_info_round_trips_and_refuses_what_it_does_not_know():
    from quadftc.bus.messages import PlantInfo
    from quadftc.sim.scenario import VehicleSpec

    assert keys.plant_info("quad") == "quadftc/@v1/plants/quad/info"
    vehicle = VehicleSpec.of({"l": 0.3}, {"m": 2.75}, "fmu").model_copy(update={"T_max": 9.0})
    info = PlantInfo(plant="quad", vehicle=vehicle, missing_inputs=("wind",), missing_initial=("omega0_x",))
    assert codec.decode_plant_info(codec.encode_plant_info(info)) == info
    good = json.loads(codec.encode_plant_info(info))
    for change, reason in (
        ({"version": 2}, Reject.version),
        ({"missing_inputs": ["gremlins"]}, Reject.value),
        ({"missing_initial": "p0_x"}, Reject.value),
        ({"vehicle": {"m": -1}}, Reject.value),
        ({"vehicle": {"source": {"m": "hearsay"}}}, Reject.value),
        ({"plant": ""}, Reject.value),
    ):
        with pytest.raises(CodecError) as caught:
            codec.decode_plant_info(json.dumps({**good, **change}).encode())
        assert caught.value.reason is reason, change
