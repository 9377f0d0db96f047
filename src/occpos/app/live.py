"""What the live consumers (safety zones, the web console, PLC interfaces) see of a job, frame by frame.

``occpos track`` (one camera) and ``occpos aggregate`` (fused cameras) both hand every frame of tracked rows to
their live consumers as one :class:`LiveFrame`: a consumer has ``update(frame)`` and ``close()``
(:class:`LiveConsumer`). In ``track`` they run behind :class:`LiveSink`, one more sink after the positions;
the aggregator calls them after each closed window. Consumers run in the job's thread and must be fast (a zone
decision is < 1 ms): anything slow (a web client, a PLC poll) reads a snapshot they keep, from its own thread.

:class:`LatencyRecorder` keeps capture-to-output latencies (s) and gives their percentiles (ms for summary.json,
s for the zones' live response time).
"""

from __future__ import annotations

import contextlib
import threading
from collections import deque
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from occpos.app.sinks import JobFrame, SinkBase
from occpos.track.tracker import TrackOutput

LATENCY_WINDOW = 10_000  # latencies kept for the percentiles (the last ~7 min at 25 frames/s)


@dataclass(frozen=True)
class CameraStatus:
    """One camera's health as the job knows it at this frame (counts since the start)."""

    name: str
    dropped: int = 0            # frames a live source dropped because the job was behind (newest kept)
    reconnects: int = 0         # reconnections of a live source / MQTT node restarts seen
    state: str = "ok"           # 'ok' | 'stale' (no frame within its max age) | 'lost'
    last_time: float | None = None  # wall clock (s, epoch) of its last frame or message


@dataclass(frozen=True)
class LiveFrame:
    """One frame (track) or closed window (aggregate) of tracked rows.

    Attributes:
        frame: frame index (track) or window index (aggregate).
        time: the frame's time (s) on the source's clock (the rows' ``time``).
        capture_time: wall clock (s, epoch) the frame was captured (live source: received; file: read), or the
            earliest member's in a fused window; None where unknown.
        rows: the confirmed tracks' rows of this frame (coasting ones with ``predicted``); ``cov`` (2, 2) m^2.
        cameras: the health of every camera of the job.
        image: (H, W, 3) uint8 BGR frame of ``camera_name`` where the job has one (track with a source).
        camera_name: the camera of ``image`` (track: its camera; aggregate: None).
    """

    frame: int
    time: float
    capture_time: float | None
    rows: list[TrackOutput]
    cameras: list[CameraStatus] = field(default_factory=list)
    image: np.ndarray | None = None
    camera_name: str | None = None


class LiveConsumer(Protocol):
    """A live consumer: zones, the web console, PLC outputs."""

    def update(self, frame: LiveFrame) -> None: ...

    def close(self) -> None: ...


class LatencyRecorder:
    """Capture-to-output latencies (s) of the last :data:`LATENCY_WINDOW` frames; thread-safe (the web console
    reads it from its own thread)."""

    def __init__(self, window: int = LATENCY_WINDOW) -> None:
        self._values: deque[float] = deque(maxlen=window)
        self._lock = threading.Lock()
        self.count = 0

    def add(self, seconds: float) -> None:
        """Record one latency (s); non-finite values are ignored."""
        if np.isfinite(seconds):
            with self._lock:
                self._values.append(float(seconds))
                self.count += 1

    def quantile_s(self, q: float) -> float | None:
        """The q-quantile (0..1) of the kept latencies (s), None before the first."""
        with self._lock:
            values = np.fromiter(self._values, float, len(self._values))
        return float(np.quantile(values, q)) if len(values) else None

    def summary_ms(self) -> dict[str, float] | None:
        """``{p50, p95, p99, max}`` in ms (summary.json ``latency_ms``), None before the first latency."""
        with self._lock:
            values = np.fromiter(self._values, float, len(self._values))
        if not len(values):
            return None
        p50, p95, p99 = np.quantile(values, [0.5, 0.95, 0.99])
        return {"p50": round(1e3 * p50, 3), "p95": round(1e3 * p95, 3), "p99": round(1e3 * p99, 3),
                "max": round(1e3 * float(values.max()), 3)}


def live_frame(jf: JobFrame, cameras: list[CameraStatus]) -> LiveFrame:
    """The live view of one ``track`` frame."""
    return LiveFrame(frame=jf.keypoints.frame, time=jf.keypoints.time, capture_time=jf.capture_time,
                     rows=list(jf.result.rows), cameras=cameras, image=jf.image, camera_name=jf.camera.name)


class LiveSink(SinkBase):
    """Runs live consumers as one sink of ``occpos track`` (after the positions sink, so a zone decision never
    precedes the row it decides on). ``status()`` gives the camera health of the current frame."""

    stage = "live"

    def __init__(self, consumers: list[LiveConsumer], status: object = None) -> None:
        self.consumers = consumers
        self.status = status  # callable () -> list[CameraStatus], or None (a single healthy camera)

    def write(self, frame: JobFrame) -> None:
        cams = self.status() if callable(self.status) else [CameraStatus(frame.camera.name)]
        lf = live_frame(frame, cams)
        for c in self.consumers:
            c.update(lf)

    def outputs(self) -> dict[str, str]:
        """What the consumers wrote or serve (summary.json ``outputs``): those with a ``files()`` method."""
        out: dict[str, str] = {}
        for c in self.consumers:
            files = getattr(c, "files", None)
            if callable(files):
                out.update(files())
        return out

    def close(self) -> None:
        with contextlib.ExitStack() as stack:  # every consumer closed, even when one fails
            for c in self.consumers:
                stack.callback(c.close)
