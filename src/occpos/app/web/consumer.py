"""The console's live consumer: the job thread's side of the web console (``update`` per frame, ``close``).

``update`` keeps an immutable snapshot of the frame (the state without the ages of the health panel, which are
computed when a client reads it), feeds the camera image to its video feed, updates the metrics and wakes the
pushers; it never waits for a client. The server thread reads through :meth:`WebConsumer.state`,
:meth:`scene`, :meth:`events` and the write methods (token-checked by the server).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import Any

from occpos.app.live import LiveFrame
from occpos.app.web.hub import Hub
from occpos.app.web.metrics import Metrics
from occpos.app.web.scene import scene_json
from occpos.app.web.state import Health, state_json, zones_json
from occpos.app.web.video import VideoFeed, VideoFrame
from occpos.camera.model import Camera
from occpos.config import WebConfig


@dataclass(frozen=True)
class Snapshot:
    """One frame as the console serves it: ``seq`` (frames seen, 1-based), the state (health filled on read)."""

    seq: int
    state: dict[str, Any]


class WebConsumer:
    """Live consumer of ``track`` / ``aggregate`` for the web console.

    ``cameras``: the job's posed cameras (scene, video overlay); ``zones``: the zone live consumer or None;
    ``broker``: the text of ``health.broker`` ('none' without one).
    """

    def __init__(self, cfg: WebConfig, cameras: list[Camera], zones: Any = None, broker: str = "none",
                 token: str | None = None) -> None:
        self.cfg = cfg
        self.cameras = {c.name: c for c in cameras}
        self.zones = zones
        self.broker = broker
        self.token = token
        self.health = Health()
        self.metrics = Metrics()
        self.hub = Hub(cfg.max_clients)
        self.feeds: dict[str, VideoFeed] = {}
        self._lock = threading.Lock()
        self._snap: Snapshot | None = None
        self._scene = scene_json(cameras, zones, cfg.trail_s, cfg.map_range)
        self.server: Any = None  # occpos.app.web.server.WebServer, stopped by close()
        self.url: str | None = None  # where it served (set when the server started)

    # ---------------------------------------------------------------- job thread
    def update(self, frame: LiveFrame) -> None:
        latency = self.health.observe(frame)
        state = state_json(frame, self.zones, [], self.broker)
        with self._lock:
            seq = (self._snap.seq if self._snap is not None else 0) + 1
            self._snap = Snapshot(seq, state)
        self._feed(frame, seq)
        self.metrics.observe(frame, latency)
        self.hub.notify()

    def _feed(self, frame: LiveFrame, seq: int) -> None:
        name = frame.camera_name
        if frame.image is None or name is None or name not in self.cameras:
            return
        feed = self.feeds.get(name)
        if feed is None:
            feed = self.feeds[name] = VideoFeed(self.cameras[name], self.cfg.jpeg_quality)
        feed.put(VideoFrame(seq, frame.image, tuple(frame.rows)))

    def files(self) -> dict[str, str]:
        """The console's URL while it serves (summary.json ``outputs.web_console``)."""
        return {"web_console": self.url} if self.url else {}

    def close(self) -> None:
        """Stop the streams and the server (idempotent: the job's exit stack and its live sink both call it)."""
        self.hub.close()
        server, self.server = self.server, None
        if server is not None:
            server.stop()

    # ---------------------------------------------------------------- server thread
    def state(self) -> tuple[int, dict[str, Any] | None]:
        """(seq, the newest state with the health of now), (0, None) before the first frame."""
        with self._lock:
            snap = self._snap
        if snap is None:
            return 0, None
        st = dict(snap.state)  # people of the newest frame; zones and health as they are now (a stalled
        st["zones"] = zones_json(self.zones)  # source shows its growing age and the watchdog's faults)
        st["health"] = {"cameras": self.health.cameras_json(), "broker": self.broker}
        return snap.seq, st

    def metrics_text(self) -> bytes:
        """The metrics, the gauges of frames/s and zone states as of now."""
        self.metrics.set_now(self.health.cameras_json(), zones_json(self.zones))
        return self.metrics.text()

    def scene(self) -> dict[str, Any]:
        """The scene with the separation distance in use now (it follows the live response time)."""
        sc = dict(self._scene)
        sc["video"] = sorted(self.feeds)  # the cameras /video/CAMERA streams (those the job has frames of)
        if self.zones is not None and getattr(self.zones, "zone_file", None) is not None:
            sc["separation"] = round(float(self.zones.separation_in_use()), 4)
            if hasattr(self.zones, "separations_in_use"):  # per zone (ISO/TS 15066 machine terms differ)
                sc["separations"] = [round(v, 4) for v in self.zones.separations_in_use()]
        return sc

    def events(self) -> list[dict[str, Any]]:
        """The zone consumer's recent events (events.jsonl objects), oldest first."""
        recent = getattr(self.zones, "recent_events", None)
        if recent is None:
            return []
        for _ in range(10):  # the job thread appends meanwhile: copy again if the deque changed under the copy
            try:
                return [e.record() for e in list(recent)]
            except RuntimeError:
                continue
        return []

    def zone_names(self) -> list[str]:
        zf = getattr(self.zones, "zone_file", None)
        return [z.name for z in zf.zones] if zf is not None else []

    def set_active(self, names: list[str]) -> None:
        self.zones.set_active(names)

    def reset_interlock(self, zone: str) -> bool:
        """False when the zone consumer refused (the interlock does not hold the zone)."""
        return self.zones.reset_interlock(zone) is not False

