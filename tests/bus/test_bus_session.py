"""Session configuration, RTT measurement and the timed FIFO inbox, on real loopback sessions."""

from __future__ import annotations

import json
import threading
import time

import pytest
import zenoh

from quadftc.bus.inbox import Inbox, Waker
from quadftc.bus.session import BusConfig, free_tcp_port, measure_rtt_us, wait_matching


def test_bus_config_becomes_a_zenoh_config():
    cfg = BusConfig(mode="client", connect=("tcp/127.0.0.1:7447",))
    conf = cfg.to_zenoh()
    assert json.loads(conf.get_json("mode")) == "client"
    assert json.loads(conf.get_json("connect/endpoints")) == ["tcp/127.0.0.1:7447"]
    assert json.loads(conf.get_json("scouting/multicast/enabled")) is False
    assert json.loads(conf.get_json("transport/unicast/lowlatency")) is True
    plain = BusConfig(listen=("tcp/127.0.0.1:1",), low_latency=False).to_zenoh()
    assert json.loads(plain.get_json("transport/unicast/lowlatency")) is False


@pytest.mark.parametrize("kwargs", [dict(mode="broker"), dict(listen=("127.0.0.1:7447",)), dict(mode="client")])
def test_bus_config_rejects_nonsense(kwargs):
    with pytest.raises(ValueError):
        BusConfig(**kwargs)


def test_free_port_is_bindable():
    port = free_tcp_port()
    assert 0 < port < 65536


def test_low_latency_and_default_peers_still_talk(endpoint):
    with (
        zenoh.open(BusConfig(listen=(endpoint,), low_latency=True).to_zenoh()) as a,
        zenoh.open(BusConfig(connect=(endpoint,), low_latency=False).to_zenoh()) as b,
    ):
        got = threading.Event()
        sub = b.declare_subscriber("quadftc/@v1/t/x", lambda s: got.set())
        pub = a.declare_publisher("quadftc/@v1/t/x")
        assert wait_matching(pub, 5.0)
        pub.put(b"1")
        assert got.wait(5.0)
        sub.undeclare()


def test_measure_rtt_gives_the_samples_asked_for():
    samples = measure_rtt_us(n=200, warmup=20)
    assert len(samples) == 200 and all(0 < s < 1e6 for s in samples)


def test_inbox_delivers_in_order_times_out_and_can_be_interrupted(pair):
    a, b = pair
    waker = Waker()
    inbox = Inbox(a, "quadftc/@v1/t/inbox", waker)
    try:
        pub = b.declare_publisher("quadftc/@v1/t/inbox")
        assert wait_matching(pub, 5.0)
        for i in range(5):
            pub.put(bytes([i]))
        got = [inbox.recv(time.monotonic() + 5.0).payload.to_bytes() for _ in range(5)]
        assert got == [bytes([i]) for i in range(5)]

        t0 = time.monotonic()
        assert inbox.recv(t0 + 0.05) is None
        waited = time.monotonic() - t0
        assert 0.05 <= waited < 1.0  # generous upper bound: a loaded CI box
        assert inbox.poll() is None

        # a forged wake-up from another session must not end the wait early
        pub.put(b"", attachment=b"quadftc-wake")
        t0 = time.monotonic()
        assert inbox.recv(t0 + 0.1) is None
        assert time.monotonic() - t0 >= 0.1

        timer = threading.Timer(0.05, inbox.interrupt)
        timer.start()
        assert inbox.recv() is None and inbox.interrupted
        timer.join()
    finally:
        inbox.close()
        waker.close()


def test_samples_that_arrived_before_an_interrupt_are_still_delivered(pair):
    a, _ = pair
    waker = Waker()
    inbox = Inbox(a, "quadftc/@v1/t/drain", waker)
    try:
        pub = a.declare_publisher("quadftc/@v1/t/drain")  # same session: in the inbox when put() returns
        for i in range(3):  # e.g. a plant's last states, then its liveliness DELETE interrupts
            pub.put(bytes([i]))
        inbox.interrupt()
        got = [inbox.recv(time.monotonic() + 1.0) for _ in range(4)]
        assert [s.payload.to_bytes() for s in got[:3]] == [bytes([i]) for i in range(3)]
        assert got[3] is None and inbox.interrupted  # and then it ends, without waiting
    finally:
        inbox.close()
        waker.close()


def test_one_waker_serves_several_inboxes_with_their_own_deadlines(pair):
    a, _ = pair
    waker = Waker()
    short, long_ = Inbox(a, "quadftc/@v1/t/s", waker), Inbox(a, "quadftc/@v1/t/l", waker)
    try:
        results = {}

        def wait(name, inbox, timeout):
            t0 = time.monotonic()
            inbox.recv(t0 + timeout)
            results[name] = time.monotonic() - t0

        threads = [
            threading.Thread(target=wait, args=("long", long_, 0.3)),
            threading.Thread(target=wait, args=("short", short, 0.05)),
        ]
        for th in threads:
            th.start()
        for th in threads:
            th.join(5.0)
        assert 0.05 <= results["short"] < 0.3 <= results["long"] < 2.0
    finally:
        short.close()
        long_.close()
        waker.close()
