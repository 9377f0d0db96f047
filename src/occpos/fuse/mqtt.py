"""MQTT transport (paho-mqtt 2.x, callback API version 2): broker URLs, the edge-node publisher, the aggregator's
subscriber.

Both sides connect asynchronously and let paho's network thread reconnect with exponential backoff
(``mqtt.reconnect_min`` doubling up to ``mqtt.reconnect_max``); the subscriber re-subscribes on every
(re)connection, so a broker restart without persistence is survived. Nothing here raises on broker loss after
construction: the publisher counts what the broker acknowledged (QoS >= 1; QoS 0: what was written to the
socket) and what it did not, the subscriber simply receives nothing meanwhile. Only a real loss of the
connection is logged, not the client's own disconnection at close.

URLs: ``mqtt://[user:pass@]host[:port][/topic]`` (default port 1883), ``mqtts://`` (TLS, default 8883); ``tcp://``
and ``ssl://`` are accepted as aliases. The path is the topic (``{camera}`` is replaced by the camera id).
Topic names and filters are checked against MQTT 3.1.1 section 4.7 (:func:`check_topic`) before connecting.
TLS: the broker's certificate is verified against ``tls_ca`` (or the system's CAs); ``tls_cert`` / ``tls_key``
authenticate this client with a certificate (brokers with ``require_certificate true``). Connecting without
TLS to a broker that is not on this machine logs one warning.
"""

from __future__ import annotations

import ipaddress
import logging
import math
import os
import queue
import ssl
import threading
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any
from urllib.parse import unquote, urlsplit

from occpos.errors import InputError, SourceError
from occpos.estimate.records import PersonEstimate
from occpos.fuse.messages import encode_estimates

if TYPE_CHECKING:
    from occpos.config import MqttConfig

log = logging.getLogger("occpos.mqtt")

_SCHEMES = {"mqtt": (1883, False), "tcp": (1883, False), "mqtts": (8883, True), "ssl": (8883, True)}
_MAX_QUEUED = 1000  # messages paho keeps while disconnected (QoS > 0): ~100 s of one camera at 10 fps


@dataclass
class BrokerURL:
    host: str
    port: int
    topic: str
    tls: bool
    username: str | None = None
    password: str | None = None

    def __str__(self) -> str:
        scheme = "mqtts" if self.tls else "mqtt"
        return f"{scheme}://{self.host}:{self.port}/{self.topic}"


def parse_url(url: str, default_topic: str = "") -> BrokerURL:
    """``mqtt://[user:pass@]host[:port][/topic]`` -> :class:`BrokerURL`; :class:`InputError` when malformed."""
    try:
        parts = urlsplit(url)
        port = parts.port
    except ValueError as exc:
        raise InputError(f"broker URL {url!r}: {exc}") from None
    if parts.scheme not in _SCHEMES:
        raise InputError(f"broker URL {url!r}: expected mqtt://HOST[:PORT][/TOPIC] (or mqtts://)")
    if not parts.hostname:
        raise InputError(f"broker URL {url!r}: missing host")
    default_port, tls = _SCHEMES[parts.scheme]
    topic = unquote(parts.path.lstrip("/")) or default_topic
    if parts.query or parts.fragment:
        raise InputError(f"broker URL {url!r}: unexpected '?' or '#' part (quote '#' wildcards as %23)")
    return BrokerURL(parts.hostname, port or default_port, topic, tls,
                     unquote(parts.username) if parts.username else None,
                     unquote(parts.password) if parts.password else None)


def check_topic(topic: str, what: str, wildcards: bool) -> str:
    """``topic`` itself when it is a valid MQTT 3.1.1 topic filter (``wildcards``) or topic name (section 4.7:
    non-empty, at most 65535 UTF-8 bytes, no NUL; ``#`` only as the whole last level, ``+`` only as a whole
    level; a name has neither), else :class:`InputError` naming ``what`` (e.g. '--topic')."""
    if not isinstance(topic, str) or not topic:
        raise InputError(f"{what}: expected a non-empty MQTT topic")
    if "\0" in topic or len(topic.encode("utf-8", "surrogatepass")) > 65535:
        raise InputError(f"{what}: {topic!r:.60}: an MQTT topic has no NUL character and at most 65535 bytes")
    levels = topic.split("/")
    for k, level in enumerate(levels):
        if not wildcards and ("+" in level or "#" in level):
            raise InputError(f"{what}: {topic!r}: a topic to publish on cannot contain the wildcards + or #")
        if ("#" in level and (level != "#" or k != len(levels) - 1)) or ("+" in level and level != "+"):
            raise InputError(f"{what}: {topic!r}: '#' must be the whole last level and '+' a whole level "
                             "(e.g. occpos/+/people or occpos/#)")
    return topic


def topic_camera(topic_filter: str, topic: str) -> str | None:
    """The level of ``topic`` that the first ``+`` of ``topic_filter`` matched (the camera id of
    ``occpos/<camera>/people`` under ``occpos/+/people``); None when the filter has no ``+``."""
    levels = topic_filter.split("/")
    if "+" not in levels:
        return None
    k = levels.index("+")
    parts = topic.split("/")
    return parts[k] if k < len(parts) else None


def is_loopback(host: str) -> bool:
    """Whether ``host`` names this machine (``localhost`` or a loopback address)."""
    if host.lower() in ("localhost", "localhost.localdomain", "ip6-localhost"):
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


@dataclass
class TlsFiles:
    """PEM files of a TLS connection: ``ca`` verifies the broker (None: the system's CAs); ``cert`` + ``key``
    authenticate this client (mutual TLS). Empty strings count as None (config defaults)."""

    ca: str | None = None
    cert: str | None = None
    key: str | None = None

    @classmethod
    def resolve(cls, cfg: MqttConfig, ca: str | None, cert: str | None, key: str | None) -> TlsFiles:
        """Explicit files first, else the config's ``mqtt.tls_ca`` / ``tls_cert`` / ``tls_key``."""
        return cls(ca or cfg.tls_ca or None, cert or cfg.tls_cert or None, key or cfg.tls_key or None)

    @property
    def any(self) -> bool:
        return bool(self.ca or self.cert)

    def apply(self, c: Any) -> None:
        """Configure paho's client ``c`` (files checked first: :class:`InputError` naming the file)."""
        if self.key and not self.cert:
            raise InputError(f"{self.key}: a TLS client key needs its certificate (--tls-cert / mqtt.tls_cert)")
        for path, what in ((self.ca, "TLS CA"), (self.cert, "TLS client certificate"), (self.key, "TLS client key")):
            if path and not os.path.isfile(path):
                raise InputError(f"{path}: {what} file not found")
        try:
            c.tls_set(ca_certs=self.ca, certfile=self.cert, keyfile=self.key, cert_reqs=ssl.CERT_REQUIRED)
        except (ssl.SSLError, OSError, ValueError) as exc:
            names = ", ".join(p for p in (self.ca, self.cert, self.key) if p)
            raise InputError(f"{names}: cannot use as TLS files ({exc})") from None


def _client(client_id: str, cfg: MqttConfig, username: str | None, password: str | None, tls_files: TlsFiles,
            url: BrokerURL, clean_session: bool = True) -> Any:
    import paho.mqtt.client as mqtt

    c = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2, client_id=client_id, clean_session=clean_session,
                    protocol=mqtt.MQTTv311)
    if username is not None:
        c.username_pw_set(username, password)
    if url.tls or tls_files.any:
        tls_files.apply(c)
    elif not is_loopback(url.host):
        log.warning("broker %s:%d: connecting without TLS: %scamera positions cross the network in clear text "
                    "(use mqtts:// and --tls-ca)", url.host, url.port,
                    "the password and " if password else "")
    # paho annotates the delays as int; it uses them as float seconds (mqtt.reconnect_min default 0.5 s)
    c.reconnect_delay_set(cfg.reconnect_min, cfg.reconnect_max)  # type: ignore[arg-type]
    c.max_queued_messages_set(_MAX_QUEUED)
    return c


def _reason(rc: Any) -> str:
    return str(getattr(rc, "getName", lambda: rc)())


class _Connection:
    """Connection state shared by publisher and subscriber (callbacks run in paho's thread)."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.connected = threading.Event()
        self.connects = 0
        self.disconnects = 0
        self.refused: str | None = None
        self.closing = False  # set before our own disconnect(): that one is not a loss

    def on_connect(self, client: Any, userdata: Any, flags: Any, rc: Any, properties: Any = None) -> None:
        if getattr(rc, "is_failure", False):
            self.refused = _reason(rc)
            log.warning("%s: broker refused the connection: %s", self.name, self.refused)
            return
        self.refused = None
        self.connects += 1
        self.connected.set()
        if self.connects > 1:
            log.info("%s: reconnected to the broker", self.name)

    def on_disconnect(self, client: Any, userdata: Any, flags: Any, rc: Any, properties: Any = None) -> None:
        if self.connected.is_set() and not self.closing:
            self.disconnects += 1
            log.warning("%s: disconnected from the broker (%s); reconnecting with backoff", self.name, _reason(rc))
        self.connected.clear()


def _start(c: Any, url: BrokerURL, cfg: MqttConfig, name: str) -> None:
    try:
        c.connect_async(url.host, url.port, keepalive=max(1, int(round(cfg.keepalive))))
    except (OSError, ValueError) as exc:
        raise SourceError(f"broker {url.host}:{url.port}: cannot connect ({exc})") from None
    c.loop_start()


def _stop(c: Any, conn: _Connection) -> None:
    """Our own disconnection (not logged as a loss), then paho's network thread stopped."""
    conn.closing = True
    try:
        c.disconnect()
    finally:
        c.loop_stop()


class EstimatePublisher:
    """Publishes one JSON message (``occpos-estimates/1``, see :mod:`occpos.fuse.messages`) per camera frame.

    ``url`` is ``mqtt://HOST:PORT/TOPIC`` (``{camera}`` in TOPIC is replaced; no topic = ``occpos/<camera>/people``).
    ``clock_offset`` (s) is added to every capture time (per-camera clock correction). :meth:`publish` never
    raises on broker loss: with QoS > 0, paho queues up to 1000 messages while (re)connecting and sends them once
    connected, across any number of reconnections; :meth:`close` waits up to ``mqtt.flush_timeout`` s for the
    broker to acknowledge them. QoS 0 messages sent while disconnected are dropped.

    **Expiry at reconnection** (``mqtt.max_backlog_age`` s, 0 = off): paho sends its whole queue at once when it
    reconnects, oldest first, so after a broker outage the aggregator first receives seconds of frames it can
    only drop as late or fuse into windows long past (measured: ~140 per camera after a 9 s outage, seconds of
    aggregator work under load while the fresh frames wait). At each reconnection, before paho sends anything,
    the messages held longer than that are taken out of its queue and counted in :attr:`expired`: never sent,
    never counted as delivered (a QoS 1 "nothing lost" check compares against :attr:`delivered` and reports
    :attr:`expired` beside it). Fresh messages keep QoS 1 as before.

    Counters: :attr:`sent` handed to paho, :attr:`delivered` acknowledged by the broker (QoS 0: written to the
    socket), :attr:`expired` taken back at a reconnection (above), :attr:`dropped` refused before that (QoS 0
    while disconnected, paho's queue full, ...); :attr:`undelivered` = sent - delivered - expired (after
    :meth:`close`: lost).
    """

    def __init__(self, url: str, camera: str, cfg: MqttConfig, *, username: str | None = None,
                 password: str | None = None, tls_ca: str | None = None, tls_cert: str | None = None,
                 tls_key: str | None = None, include_keypoints: bool = True, clock_offset: float = 0.0,
                 wait_connected: float = 0.0) -> None:
        self.url = parse_url(url, default_topic="occpos/{camera}/people")
        self.topic = check_topic(self.url.topic.replace("{camera}", camera), f"broker URL {url!r}", wildcards=False)
        self.camera, self.cfg = camera, cfg
        self.include_keypoints = include_keypoints
        self.clock_offset = float(clock_offset)
        self.qos = int(cfg.qos)
        if self.qos not in (0, 1, 2):
            raise InputError(f"mqtt.qos: expected 0, 1 or 2, got {cfg.qos}")
        self.sent = 0
        self.delivered = 0
        self.dropped = 0
        self.expired = 0
        self.bytes = 0
        self.max_backlog_age = float(cfg.max_backlog_age)
        self._queued_at: dict[int, float] = {}  # mid -> monotonic s when handed to paho (expiry on; QoS > 0)
        self._conn = _Connection(f"publisher {camera}")
        self._client = _client(f"occpos-node-{camera}-{os.getpid()}-{id(self) & 0xFFFF:x}", cfg,
                               username if username is not None else self.url.username,
                               password if password is not None else self.url.password,
                               TlsFiles.resolve(cfg, tls_ca, tls_cert, tls_key), self.url)
        self._client.on_connect = self._on_connect
        self._client.on_disconnect = self._conn.on_disconnect
        self._client.on_publish = self._on_publish
        _start(self._client, self.url, cfg, self._conn.name)
        if wait_connected > 0:
            self.wait_connected(wait_connected)

    def _on_publish(self, client: Any, userdata: Any, mid: int, rc: Any = None, properties: Any = None) -> None:
        self.delivered += 1  # paho's thread: the broker's PUBACK (QoS 1), PUBCOMP (QoS 2), or written (QoS 0)
        self._queued_at.pop(mid, None)  # under paho's message lock (see publish_payload)

    def _on_connect(self, client: Any, userdata: Any, flags: Any, rc: Any, properties: Any = None) -> None:
        self._conn.on_connect(client, userdata, flags, rc, properties)
        if not getattr(rc, "is_failure", False) and self._queued_at:
            n = self._expire(time.monotonic() - self.max_backlog_age)
            if n:
                log.warning("publisher %s: %d queued message(s) older than mqtt.max_backlog_age = %g s expired at "
                            "the reconnection (not sent: stale live data; %d expired so far)", self.camera, n,
                            self.max_backlog_age, self.expired)

    def _expire(self, before: float) -> int:
        """Take the messages handed to paho before monotonic ``before`` s out of its queue (paho's thread, in
        on_connect: paho sends its queue right after this callback); returns how many. Uses paho 2.x's
        ``_out_messages`` / ``_out_message_mutex`` (no public API removes a queued message;
        tests/fuse/test_mqtt.py checks this against the installed paho)."""
        out = getattr(self._client, "_out_messages", None)
        lock = getattr(self._client, "_out_message_mutex", None)
        if out is None or lock is None:
            return 0
        n = 0
        with lock:
            old = [mid for mid, t in self._queued_at.items() if t < before]
            for mid in old:
                del self._queued_at[mid]
                if out.pop(mid, None) is not None:
                    n += 1
        self.expired += n
        return n

    @property
    def connected(self) -> bool:
        return self._conn.connected.is_set()

    @property
    def connection(self) -> _Connection:
        return self._conn

    @property
    def undelivered(self) -> int:
        """Messages handed to paho and not (yet) acknowledged by the broker, nor expired."""
        return max(0, self.sent - self.delivered - self.expired)

    def wait_connected(self, timeout: float) -> bool:
        """Block up to ``timeout`` s for the first connection; True when connected."""
        return self._conn.connected.wait(timeout)

    def publish(self, frame: int, time_s: float, estimates: list[PersonEstimate]) -> None:
        """Publish this frame's estimates (capture time ``time_s`` + clock offset); never raises on broker loss."""
        payload = encode_estimates(self.camera, frame, time_s + self.clock_offset, estimates,
                                   include_keypoints=self.include_keypoints, sent=time.time())
        self.publish_payload(payload)

    def publish_payload(self, payload: bytes) -> None:
        """Publish raw bytes on the topic (also used by tests to inject malformed messages)."""
        if self.qos == 0 and not self.connected:
            self.dropped += 1
            return
        try:
            info = self._publish_timed(payload)
        except (OSError, ValueError, RuntimeError) as exc:  # paho raises ValueError on oversized topics etc.
            log.warning("publisher %s: publish failed (%s)", self.camera, exc)
            self.dropped += 1
            return
        if info.rc not in (0, 4):  # 0 success, 4 MQTT_ERR_NO_CONN: queued for the reconnection (QoS > 0)
            self.dropped += 1
            return
        self.sent += 1
        self.bytes += len(payload)

    def _publish_timed(self, payload: bytes) -> Any:
        """paho's publish; with expiry on (QoS > 0), the message's hand-over time is recorded under paho's
        message lock, so its PUBACK (handled under the same lock) cannot come before the record."""
        if not (self.max_backlog_age > 0 and self.qos > 0):
            return self._client.publish(self.topic, payload, qos=self.qos)
        lock = getattr(self._client, "_out_message_mutex", None) or threading.RLock()
        with lock:
            info = self._client.publish(self.topic, payload, qos=self.qos)
            if info.rc in (0, 4):
                self._queued_at[info.mid] = time.monotonic()
        return info

    def flush(self, timeout: float = 5.0) -> bool:
        """Wait until the broker has acknowledged every message handed to paho (True), reconnecting meanwhile
        if needed, or ``timeout`` s passed (False)."""
        deadline = time.monotonic() + timeout
        while self.undelivered and time.monotonic() < deadline:
            time.sleep(0.02)
        return not self.undelivered

    def close(self, timeout: float | None = None) -> None:
        """Flush (up to ``timeout`` s, default ``mqtt.flush_timeout``), disconnect; what the broker has not
        acknowledged by then is :attr:`undelivered` (logged)."""
        wait = self.cfg.flush_timeout if timeout is None else timeout
        try:
            if not self.flush(timeout=wait if math.isfinite(wait) else 0.0):
                log.warning("publisher %s: %d of %d messages not acknowledged by broker %s:%d within %g s "
                            "(%s)", self.camera, self.undelivered, self.sent, self.url.host, self.url.port, wait,
                            "never connected" if not self._conn.connects else "connection lost")
        finally:
            _stop(self._client, self._conn)

    def __enter__(self) -> EstimatePublisher:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@dataclass
class Received:
    topic: str
    payload: bytes
    received: float  # wall clock (s, time.time())


class Subscriber:
    """Subscribes to ``topic`` and hands every message to a thread-safe queue (:meth:`get`).

    Re-subscribes on each (re)connection; the queue is bounded (``maxsize`` messages): when the consumer falls
    behind, the newest messages are dropped and counted in :attr:`overflow` (stale data is useless live).
    ``session``: a persistent session name (client id ``occpos-<session>``, MQTT clean session off): with QoS >= 1
    the broker keeps the messages published while this client is away and delivers them on its return (and,
    with broker persistence on, across a broker restart).
    """

    def __init__(self, url: str, topic: str | None, cfg: MqttConfig, *, username: str | None = None,
                 password: str | None = None, tls_ca: str | None = None, tls_cert: str | None = None,
                 tls_key: str | None = None, name: str = "aggregator", maxsize: int = 100_000,
                 session: str | None = None) -> None:
        self.url = parse_url(url, default_topic="occpos/+/people")
        self.topic = check_topic(topic or self.url.topic, "--topic" if topic else f"broker URL {url!r}",
                                 wildcards=True)
        self.cfg = cfg
        self.qos = int(cfg.qos)
        self.queue: queue.Queue[Received] = queue.Queue(maxsize=maxsize)
        self.overflow = 0
        self._conn = _Connection(name)
        client_id = f"occpos-{session}" if session else f"occpos-{name}-{os.getpid()}-{id(self) & 0xFFFF:x}"
        self._client = _client(client_id, cfg,
                               username if username is not None else self.url.username,
                               password if password is not None else self.url.password,
                               TlsFiles.resolve(cfg, tls_ca, tls_cert, tls_key), self.url, clean_session=not session)
        self._client.on_connect = self._on_connect
        self._client.on_disconnect = self._conn.on_disconnect
        self._client.on_message = self._on_message
        _start(self._client, self.url, cfg, name)

    @property
    def connection(self) -> _Connection:
        return self._conn

    def _on_connect(self, client: Any, userdata: Any, flags: Any, rc: Any, properties: Any = None) -> None:
        self._conn.on_connect(client, userdata, flags, rc, properties)
        if not getattr(rc, "is_failure", False):
            client.subscribe(self.topic, qos=self.qos)

    def _on_message(self, client: Any, userdata: Any, msg: Any) -> None:
        try:
            self.queue.put_nowait(Received(msg.topic, bytes(msg.payload), time.time()))
        except queue.Full:
            self.overflow += 1

    def wait_connected(self, timeout: float) -> bool:
        return self._conn.connected.wait(timeout)

    def get(self, timeout: float) -> Received | None:
        try:
            return self.queue.get(timeout=timeout)
        except queue.Empty:
            return None

    def get_batch(self, timeout: float, max_items: int = 256) -> list[Received]:
        """Every queued message (up to ``max_items``), waiting up to ``timeout`` s for the first: one blocking
        get, then non-blocking ones (the consumer then polls the engine once per batch, not per message)."""
        first = self.get(timeout)
        if first is None:
            return []
        out = [first]
        get = self.queue.get_nowait
        try:
            while len(out) < max_items:
                out.append(get())
        except queue.Empty:
            pass
        return out

    def publish(self, topic: str, payload: bytes) -> None:
        """Publish on the same connection (fused tracks); never raises on broker loss."""
        try:
            self._client.publish(topic, payload, qos=self.qos)
        except (OSError, ValueError, RuntimeError) as exc:
            log.warning("%s: publish failed (%s)", self._conn.name, exc)

    def close(self) -> None:
        _stop(self._client, self._conn)
