"""``/metrics``: Prometheus text format from prometheus-client, on the console's own registry (not the global one,
so two jobs in one process, or the tests, never share counters).

Names (docs/console.md): ``occpos_frames_total``, ``occpos_fps{camera}``, ``occpos_latency_seconds`` (histogram,
capture -> console), ``occpos_dropped_frames_total{camera}``, ``occpos_reconnects_total{camera}``,
``occpos_zone_state{zone, state}`` (1 for the zone's current state, 0 for the others: the state-set idiom),
``occpos_zone_min_margin_meters{zone}``, ``occpos_people``.
"""

from __future__ import annotations

from typing import Any

from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram, generate_latest
from prometheus_client.exposition import CONTENT_TYPE_LATEST

from occpos.app.live import LiveFrame

CONTENT_TYPE = CONTENT_TYPE_LATEST
ZONE_STATES = ("clear", "warning", "protective", "fault", "inactive")
# capture -> console latency buckets (s): 10 ms (a fast local pipeline) to 10 s (a stalled one)
LATENCY_BUCKETS = (0.01, 0.025, 0.05, 0.1, 0.15, 0.2, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0)


class Metrics:
    """The console's metrics; ``observe`` (job thread) updates them, ``text`` (server thread) renders them."""

    def __init__(self) -> None:
        self.registry = CollectorRegistry(auto_describe=True)
        r = self.registry
        self.frames = Counter("occpos_frames", "frames (track) or fused windows (aggregate) seen", registry=r)
        self.fps = Gauge("occpos_fps", "frames per second per camera (last 5 s)", ["camera"], registry=r)
        self.latency = Histogram("occpos_latency_seconds", "capture -> console latency (s)",
                                 buckets=LATENCY_BUCKETS, registry=r)
        self.dropped = Counter("occpos_dropped_frames", "frames a live source dropped (job behind)", ["camera"],
                               registry=r)
        self.reconnects = Counter("occpos_reconnects", "source reconnections / node restarts", ["camera"],
                                  registry=r)
        self.zone_state = Gauge("occpos_zone_state", "1 for the zone's current state, 0 for the others",
                                ["zone", "state"], registry=r)
        self.zone_margin = Gauge("occpos_zone_min_margin_meters", "smallest margin d - Z - S of the zone (m)",
                                 ["zone"], registry=r)
        self.people = Gauge("occpos_people", "people tracked in the latest frame", registry=r)
        self._counts: dict[tuple[str, str], int] = {}

    def _count_to(self, counter: Counter, kind: str, camera: str, total: int) -> None:
        """Advance a labelled counter to the job's cumulative ``total`` (never backwards)."""
        seen = self._counts.get((kind, camera), 0)
        child = counter.labels(camera=camera)  # the series exists (at 0) from the first frame
        if total > seen:
            child.inc(total - seen)
            self._counts[(kind, camera)] = total

    def observe(self, frame: LiveFrame, latency_s: float | None) -> None:
        """One frame: its latency (s or None), people and the cameras' cumulative drop / reconnect counts."""
        self.frames.inc()
        self.people.set(len(frame.rows))
        if latency_s is not None and latency_s >= 0:
            self.latency.observe(latency_s)
        for cam in frame.cameras:
            self._count_to(self.dropped, "dropped", cam.name, cam.dropped)
            self._count_to(self.reconnects, "reconnects", cam.name, cam.reconnects)

    def set_now(self, cameras: list[dict[str, Any]], zones: list[dict[str, Any]]) -> None:
        """The gauges that change without frames (set when scraped): frames/s per camera, zone states."""
        for c in cameras:
            self.fps.labels(camera=c["name"]).set(c["fps"] if c["fps"] is not None else float("nan"))
        for z in zones:
            for s in dict.fromkeys((*ZONE_STATES, z["state"])):
                self.zone_state.labels(zone=z["name"], state=s).set(1.0 if z["state"] == s else 0.0)
            self.zone_margin.labels(zone=z["name"]).set(z["min_margin"] if z["min_margin"] is not None
                                                        else float("nan"))

    def text(self) -> bytes:
        """The exposition text."""
        return generate_latest(self.registry)
