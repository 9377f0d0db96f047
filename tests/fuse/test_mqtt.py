"""MQTT transport against a real Mosquitto: URLs, topics, round trip, authentication (passwords, ACLs, client
certificates), broker restart, delivery accounting."""

from __future__ import annotations

import logging
import threading
import time

import pytest

from fuse_helpers import PASSWORD, USER, free_port, make_estimate
from mqtt_broker import ACL_BROKER, CAMERA_USERS, MTLS_BROKER, PERSISTENT_BROKER, running
from occpos.config import Config
from occpos.errors import InputError, SourceError
from occpos.fuse.messages import decode_estimates, encode_estimates
from occpos.fuse.mqtt import (
    EstimatePublisher,
    Subscriber,
    TlsFiles,
    _client,
    check_topic,
    is_loopback,
    parse_url,
    topic_camera,
)


@pytest.fixture
def acl_broker(tmp_path_factory):
    yield from running(tmp_path_factory, **ACL_BROKER)


@pytest.fixture
def mtls_broker(tmp_path_factory):
    yield from running(tmp_path_factory, **MTLS_BROKER)


@pytest.fixture
def persistent_broker(tmp_path_factory):
    yield from running(tmp_path_factory, **PERSISTENT_BROKER)


def _cfg():
    cfg = Config()
    cfg.mqtt.reconnect_min, cfg.mqtt.reconnect_max = 0.1, 0.5  # fast reconnects in tests
    cfg.mqtt.flush_timeout = 1.0
    return cfg.mqtt


def test_topic_rules():
    """MQTT 3.1.1 section 4.7: '#' only as the whole last level, '+' only as a whole level; names without
    wildcards (``aggregate --topic 'a/#/b'`` used to raise inside paho's thread and leave the aggregator running
    deaf)."""
    for ok in ("occpos/+/people", "occpos/#", "#", "+", "a/+/+/b", "site/a/people", "/x"):
        assert check_topic(ok, "--topic", wildcards=True) == ok
    for bad in ("a/#/b", "a/b#", "a/+b/c", "", "a\0b", "x" * 70000):
        with pytest.raises(InputError, match="--topic"):
            check_topic(bad, "--topic", wildcards=True)
    for bad in ("occpos/+/people", "occpos/#"):
        with pytest.raises(InputError, match="wildcards"):
            check_topic(bad, "--publish", wildcards=False)
    with pytest.raises(InputError, match="--topic"):
        Subscriber("mqtt://127.0.0.1:1", "a/#/b", _cfg())
    with pytest.raises(InputError, match="wildcards"):
        EstimatePublisher("mqtt://127.0.0.1:1/occpos/+/people", "c1", _cfg())
    assert topic_camera("occpos/+/people", "occpos/c1/people") == "c1"
    assert topic_camera("site/+/+/people", "site/hall/c7/people") == "hall"
    assert topic_camera("occpos/#", "occpos/c1/people") is None


def test_plain_text_warning_only_for_remote_brokers(caplog):
    cfg = _cfg()
    assert is_loopback("localhost") and is_loopback("127.0.0.9") and is_loopback("::1")
    assert not is_loopback("192.0.2.7") and not is_loopback("broker.example")
    with caplog.at_level(logging.WARNING, logger="occpos.mqtt"):
        _client("t", cfg, None, None, TlsFiles(), parse_url("mqtt://127.0.0.1:1883"))
        _client("t", cfg, None, None, TlsFiles(), parse_url("mqtts://192.0.2.7"))  # TLS: no warning
        assert not caplog.records
        _client("t", cfg, "u", "p", TlsFiles(), parse_url("mqtt://192.0.2.7:1883"))  # TEST-NET-1, never contacted
    assert len(caplog.records) == 1
    assert "without TLS" in caplog.text and "192.0.2.7:1883" in caplog.text and "password" in caplog.text


def test_parse_url():
    u = parse_url("mqtt://user:p%40ss@broker.local:1884/site/a/people")
    assert (u.host, u.port, u.topic, u.tls, u.username, u.password) == (
        "broker.local", 1884, "site/a/people", False, "user", "p@ss")
    assert parse_url("mqtts://h").port == 8883 and parse_url("mqtts://h").tls
    assert parse_url("mqtt://h", default_topic="x/{camera}").topic == "x/{camera}"
    assert parse_url("mqtt://h/occpos/%2B/people").topic == "occpos/+/people"
    for bad in ("http://h", "mqtt://", "mqtt://h:notaport", "mqtt://h/a?b"):
        with pytest.raises(InputError):
            parse_url(bad)


def _drain(sub, n, timeout=5.0):
    out, deadline = [], time.monotonic() + timeout
    while len(out) < n and time.monotonic() < deadline:
        r = sub.get(0.05)
        if r is not None:
            out.append(r)
    return out


def test_publish_subscribe_round_trip(broker):
    cfg = _cfg()
    sub = Subscriber(broker.url, "occpos/+/people", cfg)
    assert sub.wait_connected(5)
    time.sleep(0.2)  # subscription acknowledged
    pub = EstimatePublisher(broker.url, "camA", cfg, wait_connected=5, clock_offset=0.25)
    try:
        for k in range(5):
            pub.publish(k, 10.0 + k / 10, [make_estimate([k, 0.0], camera="camA")])
        got = _drain(sub, 5)
        assert [r.topic for r in got] == ["occpos/camA/people"] * 5
        msgs = [decode_estimates(r.payload) for r in got]
        assert [m.frame for m in msgs] == list(range(5))
        assert msgs[2].time == pytest.approx(10.2 + 0.25)  # configured clock offset applied
        assert msgs[3].estimates[0].xy[0] == pytest.approx(3.0)
        assert pub.sent == 5 and pub.dropped == 0
    finally:
        pub.close()
        sub.close()


def test_authentication(auth_broker):
    cfg = _cfg()
    bad = Subscriber(auth_broker.url, "occpos/#", cfg, username=USER, password="wrong")
    assert not bad.wait_connected(1.5)
    assert bad.connection.refused is not None
    bad.close()
    anon = Subscriber(auth_broker.url, "occpos/#", cfg)
    assert not anon.wait_connected(1.0)
    anon.close()
    sub = Subscriber(f"mqtt://{USER}:{PASSWORD}@127.0.0.1:{auth_broker.port}", "occpos/#", cfg)
    assert sub.wait_connected(5)
    time.sleep(0.2)
    pub = EstimatePublisher(auth_broker.url + "/occpos/{camera}/people", "c9", cfg, username=USER,
                            password=PASSWORD, wait_connected=5)
    pub.publish(1, 0.0, [])
    assert len(_drain(sub, 1)) == 1
    pub.close()
    sub.close()


def test_aggregator_refused_credentials_is_a_source_error(auth_broker, tmp_path):
    from occpos.app.aggregator import run_aggregator

    cfg = Config()
    with pytest.raises(SourceError, match="refused|no connection"):
        run_aggregator(auth_broker.url, "occpos/+/people", tmp_path / "out", cfg, username=USER,
                       password="nope", connect_timeout=1.5, progress=False)


def test_survives_broker_restart(broker):
    """Without broker persistence: both sides reconnect, and a message published while the broker is down is
    queued by the publisher (QoS 1) and acknowledged after the reconnection (it reaches subscribers only if
    they re-subscribed first: the broker forgot them; see the persistent test below for zero loss)."""
    cfg = _cfg()
    sub = Subscriber(broker.url, "occpos/+/people", cfg)
    pub = EstimatePublisher(broker.url, "camB", cfg, wait_connected=5)
    try:
        assert sub.wait_connected(5)
        time.sleep(0.2)
        pub.publish(0, 0.0, [])
        assert len(_drain(sub, 1)) == 1
        broker.stop()
        time.sleep(0.3)
        pub.publish(1, 0.1, [])  # while the broker is down: queued by paho (QoS 1), never raises
        broker.start()
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and not (pub.connected and sub.connection.connects >= 2):
            time.sleep(0.05)
        assert pub.connected and sub.connection.connects >= 2, "both sides reconnect with backoff"
        time.sleep(0.3)  # re-subscription acknowledged
        for k in range(2, 5):
            pub.publish(k, k / 10, [])
        frames = {decode_estimates(r.payload).frame for r in _drain(sub, 4, timeout=5)}
        assert {2, 3, 4} <= frames
        assert pub.flush(5) and pub.sent == 5 and pub.delivered == 5 and pub.undelivered == 0
        assert sub.connection.disconnects >= 1
    finally:
        pub.close()
        sub.close()


def _publishing(pub: EstimatePublisher, period: float, live_clock: bool) -> tuple[threading.Event, threading.Thread]:
    """A thread publishing frames 0, 1, ... every ``period`` s (capture time: wall clock, or frame * period)
    until the returned event is set."""
    stop = threading.Event()

    def loop() -> None:
        k = 0
        while not stop.is_set():
            pub.publish(k, time.time() if live_clock else k * period, [])
            k += 1
            time.sleep(period)

    th = threading.Thread(target=loop)
    th.start()
    return stop, th


def test_no_message_lost_across_a_broker_restart(persistent_broker):
    """QoS 1, broker persistence and the aggregator's persistent session: a node publishing at 50 Hz through a
    broker restart loses nothing, neither the messages published while the broker was down (queued by the
    node, sent on reconnection) nor those in flight at the restart (the broker keeps the session's queue)."""
    cfg = _cfg()
    cfg.max_backlog_age = 0.0  # send everything queued (the default expires what waited > 2 s: test below)
    b = persistent_broker
    sub = Subscriber(b.url, "occpos/+/people", cfg, session="restart-test")
    pub = EstimatePublisher(b.url, "camR", cfg, wait_connected=5)
    got: set[int] = set()
    try:
        assert sub.wait_connected(5)
        time.sleep(0.3)  # SUBACK
        stop, th = _publishing(pub, 0.02, live_clock=False)
        time.sleep(1.0)
        b.restart(down_s=0.7)
        time.sleep(1.5)
        stop.set()
        th.join(5)
        assert pub.flush(10), "everything acknowledged after the reconnection"
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and len(got) < pub.sent:
            got |= {decode_estimates(r.payload).frame for r in sub.get_batch(0.1)}
        assert pub.connection.disconnects >= 1 and sub.connection.connects >= 2
        assert pub.dropped == 0 and pub.sent > 100
        assert got == set(range(pub.sent)), f"lost frames {sorted(set(range(pub.sent)) - got)}"
    finally:
        pub.close()
        sub.close()


def test_stale_backlog_expires_at_reconnection(persistent_broker):
    """Issue 17 soak: after a broker outage paho sent the node's whole queue at once, oldest first, and the
    aggregator spent seconds on frames of the outage while the fresh ones waited (lag growing per restart under
    load). With mqtt.max_backlog_age, what waited longer is taken out of the queue at the reconnection and
    counted as expired, never as delivered; everything else still arrives (QoS 1, persistent session)."""
    cfg = _cfg()
    cfg.max_backlog_age = 0.5
    b = persistent_broker
    sub = Subscriber(b.url, "occpos/+/people", cfg, session="expiry-test")
    pub = EstimatePublisher(b.url, "camE", cfg, wait_connected=5)
    got: dict[int, float] = {}  # frame -> arrival - send time (s)

    def collect(wait: float) -> None:
        for r in sub.get_batch(wait):
            m = decode_estimates(r.payload)
            got.setdefault(m.frame, r.received - m.sent)
    try:
        assert sub.wait_connected(5)
        time.sleep(0.3)  # SUBACK
        stop, th = _publishing(pub, 0.05, live_clock=True)
        time.sleep(0.8)
        b.restart(down_s=2.0)  # ~40 messages queued by the node, most of them > 0.5 s old at the reconnection
        time.sleep(1.5)
        stop.set()
        th.join(5)
        assert pub.flush(10)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and len(got) < pub.delivered:
            collect(0.1)
        assert pub.connection.disconnects >= 1
        assert pub.expired >= 20, (pub.expired, pub.sent)  # 2 s down at 20 Hz, minus the last 0.5 s
        assert pub.delivered + pub.expired == pub.sent and pub.undelivered == 0 and pub.dropped == 0
        assert len(got) == pub.delivered, "everything not expired arrives (QoS 1, persistent session)"
        # before the fix the queued frames arrived 2-2.5 s after they were sent
        assert max(got.values()) < cfg.max_backlog_age + 1.0, sorted(got.values())[-5:]
    finally:
        pub.close()
        sub.close()


def test_close_keeps_queueing_across_a_reconnection(persistent_broker):
    """Messages queued while the broker is down at the end of a run are delivered when it comes back within
    mqtt.flush_timeout (close() used to disconnect at once and lose them, counted as sent)."""
    cfg = _cfg()
    cfg.flush_timeout = 10.0
    b = persistent_broker
    sub = Subscriber(b.url, "occpos/+/people", cfg, session="close-test")
    pub = EstimatePublisher(b.url, "camQ", cfg, wait_connected=5)
    try:
        assert sub.wait_connected(5)
        time.sleep(0.3)
        b.stop()
        deadline = time.monotonic() + 5
        while pub.connected and time.monotonic() < deadline:
            time.sleep(0.02)
        for k in range(3):
            pub.publish(k, k / 10, [])
        threading.Timer(0.5, b.start).start()
        pub.close()
        assert (pub.sent, pub.delivered, pub.undelivered) == (3, 3, 0)
        got = _drain(sub, 3, timeout=5)
        assert sorted(decode_estimates(r.payload).frame for r in got) == [0, 1, 2]
    finally:
        sub.close()


def test_publisher_never_raises_without_broker_and_counts_undelivered():
    """No broker: publishing never raises, close() returns after mqtt.flush_timeout, and nothing counts as
    delivered (it used to report sent 3, dropped 0 and nothing else)."""
    cfg = _cfg()
    pub = EstimatePublisher(f"mqtt://127.0.0.1:{free_port()}", "lonely", cfg)
    for k in range(3):
        pub.publish(k, 0.0, [make_estimate([0, 0])])
    assert not pub.connected
    t0 = time.monotonic()
    pub.close()
    assert time.monotonic() - t0 < 5
    assert (pub.sent, pub.delivered, pub.undelivered) == (3, 0, 3)


def test_normal_close_logs_no_disconnection(broker, caplog):
    """Closing a client is not a broker loss: no 'disconnected ... reconnecting' line (it appeared at every
    normal shutdown)."""
    cfg = _cfg()
    with caplog.at_level(logging.INFO, logger="occpos.mqtt"):
        sub = Subscriber(broker.url, "occpos/+/people", cfg)
        pub = EstimatePublisher(broker.url, "camC", cfg, wait_connected=5)
        assert sub.wait_connected(5)
        pub.publish(0, 0.0, [])
        pub.close()
        sub.close()
        time.sleep(0.2)
    assert "disconnected" not in caplog.text
    assert pub.connection.disconnects == 0 and sub.connection.disconnects == 0
    assert pub.delivered == 1


def test_broker_acl_binds_cameras_to_their_topics(acl_broker):
    """docs/multicamera.md's ACL: camera c1's user can publish on occpos/c1/people only; what it publishes on
    occpos/c2/people (claiming to be c2) never reaches the aggregator's user."""
    cfg = _cfg()
    b = acl_broker
    sub = Subscriber(b.url, "occpos/+/people", cfg, username=USER, password=PASSWORD)
    c1 = EstimatePublisher(b.url, "c1", cfg, username="c1", password=CAMERA_USERS["c1"], wait_connected=5)
    forged = EstimatePublisher(b.url + "/occpos/c2/people", "c2", cfg, username="c1", password=CAMERA_USERS["c1"],
                               wait_connected=5)
    c2 = EstimatePublisher(b.url, "c2", cfg, username="c2", password=CAMERA_USERS["c2"], wait_connected=5)
    try:
        assert sub.wait_connected(5)
        time.sleep(0.3)
        for k in range(3):
            c1.publish(k, k / 10, [])
            forged.publish_payload(encode_estimates("c2", 100 + k, k / 10, []))
            c2.publish(k, k / 10, [])
        assert c1.flush(5) and forged.flush(5) and c2.flush(5)
        got = _drain(sub, 7, timeout=2.0)
        seen = sorted((r.topic, decode_estimates(r.payload).frame) for r in got)
        assert seen == sorted([("occpos/c1/people", k) for k in range(3)] + [("occpos/c2/people", k) for k in range(3)])
    finally:
        for c in (c1, forged, c2, sub):
            c.close()


def test_client_certificate_authentication(mtls_broker):
    """A broker with require_certificate: refused without a client certificate, accepted with one signed by its
    CA (certificates made in the test with the openssl CLI); certificate + key are checked files."""
    cfg = _cfg()
    b, pki = mtls_broker, mtls_broker.pki
    bare = Subscriber(b.url, "occpos/#", cfg, tls_ca=str(pki["ca"]))
    assert not bare.wait_connected(1.5)
    bare.close()
    sub = Subscriber(b.url, "occpos/#", cfg, tls_ca=str(pki["ca"]), tls_cert=str(pki["aggregator"]),
                     tls_key=str(pki["aggregator_key"]))
    assert sub.wait_connected(5)
    time.sleep(0.2)
    cfg_files = _cfg()
    cfg_files.tls_ca, cfg_files.tls_cert, cfg_files.tls_key = str(pki["ca"]), str(pki["c1"]), str(pki["c1_key"])
    pub = EstimatePublisher(b.url, "c1", cfg_files, wait_connected=5)  # the files from the config (mqtt.tls_*)
    try:
        pub.publish(3, 1.0, [make_estimate([1.0, 2.0], camera="c1")])
        got = _drain(sub, 1)
        assert len(got) == 1 and decode_estimates(got[0].payload).frame == 3
    finally:
        pub.close()
        sub.close()
    with pytest.raises(InputError, match="client key needs its certificate"):
        Subscriber(b.url, "occpos/#", cfg, tls_key=str(pki["c1_key"]))
    with pytest.raises(InputError, match="nope.pem: TLS client certificate file not found"):
        Subscriber(b.url, "occpos/#", cfg, tls_cert="/nonexistent/nope.pem")
    with pytest.raises(InputError, match="cannot use as TLS files"):
        Subscriber(b.url, "occpos/#", cfg, tls_cert=str(b.conf))  # not PEM


def test_tls_with_ca_file(tls_broker):
    cfg = _cfg()
    sub = Subscriber(tls_broker.url, "occpos/#", cfg, username=USER, password=PASSWORD, tls_ca=str(tls_broker.ca))
    assert sub.wait_connected(5)
    time.sleep(0.2)
    pub = EstimatePublisher(tls_broker.url, "tls-cam", cfg, username=USER, password=PASSWORD,
                            tls_ca=str(tls_broker.ca), wait_connected=5)
    pub.publish(7, 1.0, [make_estimate([1.0, 2.0], camera="tls-cam")])
    got = _drain(sub, 1)
    assert len(got) == 1 and decode_estimates(got[0].payload).frame == 7
    pub.close()
    sub.close()
    # without the CA file the self-signed certificate is refused
    untrusted = Subscriber(tls_broker.url, "occpos/#", cfg, username=USER, password=PASSWORD)
    assert not untrusted.wait_connected(1.5)
    untrusted.close()
    with pytest.raises(InputError):
        Subscriber(tls_broker.url, "occpos/#", cfg, tls_ca="/nonexistent/ca.pem")
