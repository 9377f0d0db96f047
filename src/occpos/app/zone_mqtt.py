"""The zone states on MQTT: a retained state per zone, the events, a heartbeat and a last will (issue 14).

Topics (PREFIX = ``zones.topic_prefix``, default ``occpos``; QoS ``mqtt.qos``):

* ``PREFIX/zones/NAME/state`` (retained): ``{"format": "occpos-zone-state/1", "zone", "state", "code",
  "min_margin", "track_id", "reason", "frame", "time", "seq"}`` after every decision (``time`` wall clock s,
  ``seq`` the view counter: it grows with every frame and every watchdog check).
* ``PREFIX/zones/_all/state`` (retained): the liveness of the publisher, ``{"zone": "_all", "state": "running"}``
  while it runs; ``"fault"`` from the **last will** when the process dies or loses the broker (the broker
  publishes it), and from a clean end. ``_all`` cannot be a zone name (names start with a letter or digit).
* ``PREFIX/zones/events``: every events.jsonl object, as it is written.
* ``PREFIX/zones/heartbeat``: ``{"seq", "time"}`` every ``zones.heartbeat`` s (<= 1 s) from its own thread.

**Rule for a consumer** (a PLC gateway, the web console): subscribe to ``PREFIX/zones/+/state``; a zone's
state is fault while the latest ``_all`` message is not ``running``, and otherwise the latest message of the
zone's own topic; treat a missing heartbeat (no message for a few periods) as fault too. On every (re)connection
the publisher sends the current zone states first and ``running`` after them, so a consumer never combines a
fresh ``running`` with zone states older than the last will.
"""

from __future__ import annotations

import logging
import os
import threading
import time
from typing import Any

from occpos.config import MqttConfig, ZonesConfig
from occpos.errors import SourceError
from occpos.fuse.mqtt import TlsFiles, _client, _Connection, _start, _stop, check_topic, parse_url
from occpos.jsonio import to_json
from occpos.zones.view import ZoneView

log = logging.getLogger("occpos.zones")

ALL = "_all"  # the liveness topic level: every zone's state is fault while it is not 'running'


class ZoneMqtt:
    """Publishes :class:`~occpos.zones.view.ZoneView` s on ``url`` (``mqtt://[user:pass@]HOST[:PORT]``, the path
    is ignored: topics come from ``zones.topic_prefix``). Connects before returning (``connect_timeout`` s, else
    :class:`SourceError`, exit 4); never raises on a later broker loss (paho reconnects, the will fires)."""

    def __init__(self, url: str, names: list[str], mqtt_cfg: MqttConfig, cfg: ZonesConfig, *,
                 username: str | None = None, password: str | None = None, tls: TlsFiles | None = None,
                 connect_timeout: float = 10.0) -> None:
        self.url = parse_url(url)
        prefix = check_topic(cfg.topic_prefix, "zones.topic_prefix", wildcards=False).rstrip("/")
        self.base = f"{prefix}/zones"
        self.qos = int(mqtt_cfg.qos)
        self.names = list(names)
        self.period = float(cfg.heartbeat)
        self.published = 0
        self._view: ZoneView | None = None
        self._lock = threading.Lock()
        self._conn = _Connection("zone outputs")
        self._client = _client(f"occpos-zones-{os.getpid()}-{id(self) & 0xFFFF:x}", mqtt_cfg,
                               username if username is not None else self.url.username,
                               password if password is not None else self.url.password,
                               tls or TlsFiles.resolve(mqtt_cfg, None, None, None), self.url)
        self._client.will_set(self.topic(ALL), self._liveness("fault", "last will: the occpos process died or "
                              "lost the broker"), qos=max(self.qos, 1), retain=True)
        self._client.on_connect = self._on_connect
        self._client.on_disconnect = self._conn.on_disconnect
        _start(self._client, self.url, mqtt_cfg, self._conn.name)
        if not self._conn.connected.wait(connect_timeout):
            _stop(self._client, self._conn)
            why = f" ({self._conn.refused})" if self._conn.refused else ""
            raise SourceError(f"zone MQTT broker {self.url.host}:{self.url.port}: no connection within "
                              f"{connect_timeout:g} s{why}")
        self._stop_beat = threading.Event()
        self._beat = threading.Thread(target=self._heartbeat, name="occpos-zone-heartbeat", daemon=True)
        self._beat.start()

    def topic(self, zone: str) -> str:
        return f"{self.base}/{zone}/state"

    def _liveness(self, state: str, reason: str) -> bytes:
        return to_json({"format": "occpos-zone-state/1", "zone": ALL, "state": state, "reason": reason,
                        "time": time.time()}).encode()

    def _send(self, topic: str, payload: bytes, retain: bool = False) -> None:
        try:
            self._client.publish(topic, payload, qos=self.qos, retain=retain)
            self.published += 1
        except (OSError, ValueError, RuntimeError) as exc:  # never raise into the job on broker trouble
            log.warning("zone MQTT: publish on %s failed (%s)", topic, exc)

    def _states(self, view: ZoneView) -> None:
        for z in view.zones:
            self._send(self.topic(z.name), to_json(z.record(view.seq, view.time)).encode(), retain=True)

    def _on_connect(self, client: Any, userdata: Any, flags: Any, rc: Any, properties: Any = None) -> None:
        self._conn.on_connect(client, userdata, flags, rc, properties)
        if getattr(rc, "is_failure", False):
            return
        with self._lock:
            view = self._view
        if view is not None:
            self._states(view)  # current states first, then 'running' (module docstring)
        self._send(self.topic(ALL), self._liveness("running", "publishing"), retain=True)

    def update(self, view: ZoneView, events: list[dict]) -> None:
        """Publish the zones' states (retained) and the events."""
        with self._lock:
            self._view = view
        self._states(view)
        for ev in events:
            self._send(f"{self.base}/events", to_json(ev).encode())

    def _heartbeat(self) -> None:
        seq = 0
        while not self._stop_beat.wait(self.period):
            seq += 1
            self._send(f"{self.base}/heartbeat", to_json({"seq": seq, "time": time.time()}).encode())

    def close(self) -> None:
        """Stop the heartbeat, mark every zone fault (``_all``), wait briefly for the broker, disconnect."""
        self._stop_beat.set()
        self._beat.join(timeout=5)
        try:
            info = self._client.publish(self.topic(ALL), self._liveness("fault", "stopped: the job ended"),
                                        qos=max(self.qos, 1), retain=True)
            info.wait_for_publish(timeout=2.0)
        except (OSError, ValueError, RuntimeError) as exc:
            log.warning("zone MQTT: the final fault state was not delivered (%s)", exc)
        finally:
            _stop(self._client, self._conn)
