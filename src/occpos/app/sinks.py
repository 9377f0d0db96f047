"""Output sinks of the per-camera jobs: each takes one :class:`JobFrame` per frame.

A sink is anything with ``write(frame)``, ``close()`` and ``outputs()`` (what it wrote, for summary.json), used as
a context manager; the job's frame loop feeds every sink in order and closes them all on every path (a normal end,
an error, Ctrl-C). Every file sink flushes per frame, so an interrupted run leaves complete lines. Zones, the web
console and PLC interfaces plug in as further sinks.

Sinks here: :class:`PositionsSink` (positions.csv/.jsonl), :class:`KeypointsSink` (the pose stage's keypoints.jsonl),
:class:`VideoSink` (annotated.avi), :class:`MapSink` (map.png, at close), :class:`SmoothedSink`
(positions_smoothed.csv/.jsonl, at close), :class:`PublishSink` (per-camera estimates over MQTT).
"""

from __future__ import annotations

import contextlib
import signal
import threading
import time as _time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, TypeVar

import numpy as np

from occpos.camera.model import Camera
from occpos.config import MqttConfig, TrackConfig
from occpos.pose.keypoints import FrameKeypoints, KeypointsWriter
from occpos.track.output import PositionsWriter
from occpos.track.smoother import smooth_tracks
from occpos.track.stage import FrameResult
from occpos.track.tracker import Tracker, TrackOutput
from occpos.viz.floor_map import write_map
from occpos.viz.overlay import VideoAnnotator, annotate

_S = TypeVar("_S", bound="SinkBase")
_GREY = 64  # grey level of the stand-in image drawn under keypoints when the job has no frame


@dataclass
class JobFrame:
    """What the sinks see of one frame.

    Attributes:
        keypoints: the frame's keypoints (original pixels).
        result: the camera stage's result (rows, estimates, track ids).
        camera: the stage's camera (K rescaled where the frames' size asked for it).
        image: (H, W, 3) uint8 BGR frame where the job has one, else None.
        detected: True when the keypoints were detected by the pose model in this run (not read from a file).
        capture_time: wall clock (s, epoch) the frame was captured (live source: received; file: read), or None.
    """

    keypoints: FrameKeypoints
    result: FrameResult
    camera: Camera
    image: np.ndarray | None = None
    detected: bool = False
    capture_time: float | None = None


@contextlib.contextmanager
def whole_frame() -> Iterator[None]:
    """Hold SIGINT / SIGTERM back while one frame goes to every sink, then deliver them to the handlers they had
    (the CLI's raise KeyboardInterrupt): an interrupted run never stops between two sinks (positions.csv with
    frame 18 while summary.json says the last frame was 17). Outside the main thread (where handlers cannot be
    installed) a plain pass-through."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    got: list[int] = []
    previous = {sig: signal.signal(sig, lambda signum, _frame: got.append(signum))
                for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    for signum in dict.fromkeys(got):
        signal.raise_signal(signum)


class LatencySink(Protocol):
    """Where a sink records capture-to-output latencies (s)."""

    def add(self, seconds: float) -> None: ...


class LatencyTrend:
    """The median latency of each block of ``block`` frames (s), for summary.json ``latency_trend_ms``: a backlog
    that grows shows as rising block medians. Bounded: beyond ``max_blocks`` neighbouring blocks are merged (the
    block doubles)."""

    def __init__(self, block: int = 50, max_blocks: int = 200) -> None:
        self.block, self.max_blocks = block, max_blocks
        self._current: list[float] = []
        self.medians: list[float] = []

    def add(self, seconds: float) -> None:
        self._current.append(float(seconds))
        if len(self._current) >= self.block:
            self.medians.append(float(np.median(self._current)))
            self._current = []
            if len(self.medians) >= self.max_blocks:
                m = np.asarray(self.medians[: len(self.medians) // 2 * 2]).reshape(-1, 2)
                self.medians = list(m.mean(axis=1))  # two blocks' medians -> one (approximate median)
                self.block *= 2

    def summary_ms(self) -> dict | None:
        """``{frames_per_block, p50: [ms per block]}``; the last, partial block included; None before data."""
        meds = self.medians + ([float(np.median(self._current))] if self._current else [])
        if not meds:
            return None
        return {"frames_per_block": self.block, "p50": [round(1e3 * m, 3) for m in meds]}


class Sink(Protocol):
    """The sink contract; ``stage`` names the sink's share of the timings in summary.json."""

    stage: str

    def write(self, frame: JobFrame) -> None: ...

    def close(self) -> None: ...

    def outputs(self) -> dict[str, str]: ...


class SinkBase:
    """Context-manager plumbing shared by the sinks: ``with S(...) as s`` closes it on every path."""

    stage = "write"

    def write(self, frame: JobFrame) -> None:
        raise NotImplementedError

    def close(self) -> None:
        """Nothing to release (sinks with files override this)."""

    def outputs(self) -> dict[str, str]:
        return {}

    def __enter__(self: _S) -> _S:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class PositionsSink(SinkBase):
    """positions.csv + positions.jsonl: the confirmed tracks' rows, flushed per frame; the JSONL rows carry the
    frame's ``capture_time`` and their ``output_time`` (wall clock s). With ``latency`` (an object with
    ``add(seconds)``, e.g. :class:`occpos.app.live.LatencyRecorder`) every frame with a capture time records
    output_time - capture_time there, also frames without rows (their output is the absence of a row)."""

    stage = "write"

    def __init__(self, outdir: Path, extra_columns: tuple[str, ...] = (), latency: LatencySink | None = None
                 ) -> None:
        self.writer = PositionsWriter(outdir, extra_columns=extra_columns, times=True)
        self.latency = latency
        self.trend = LatencyTrend()

    @property
    def rows(self) -> int:
        return self.writer.rows

    def write(self, frame: JobFrame) -> None:
        out_t = self.writer.write(frame.result.rows, frame.capture_time)
        if frame.capture_time is not None:
            lat = out_t - frame.capture_time
            self.trend.add(lat)
            if self.latency is not None:
                self.latency.add(lat)

    def close(self) -> None:
        self.writer.close()

    def outputs(self) -> dict[str, str]:
        return {"positions": str(self.writer.csv_path), "positions_jsonl": str(self.writer.jsonl_path)}


class KeypointsSink(SinkBase):
    """keypoints.jsonl: the keypoints the pose model detected in this run (occpos-keypoints/1)."""

    stage = "pose"

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self.writer = KeypointsWriter(self.path)

    def write(self, frame: JobFrame) -> None:
        if frame.detected:
            self.writer.write(frame.keypoints)

    def close(self) -> None:
        self.writer.close()

    def outputs(self) -> dict[str, str]:
        return {"keypoints": str(self.path)}


class VideoSink(SinkBase):
    """annotated.avi (MJPG): each frame with skeletons, floor points and track ids; a grey frame of the
    camera's size where the job has no image. Opened at the first frame (its size)."""

    stage = "video"

    def __init__(self, path: Path, fps: float) -> None:
        self.path, self.fps = Path(path), fps
        self.video: VideoAnnotator | None = None

    def write(self, frame: JobFrame) -> None:
        image = frame.image
        if image is None:
            w, h = frame.camera.image_size
            image = np.full((h, w, 3), _GREY, np.uint8)
        if self.video is None:
            self.video = VideoAnnotator(self.path, self.fps, (image.shape[1], image.shape[0]))
        self.video.write(annotate(image, frame.camera, frame.result))

    def close(self) -> None:
        if self.video is not None:
            self.video.close()

    def outputs(self) -> dict[str, str]:
        return {"video": str(self.video.path)} if self.video is not None else {}


class MapSink(SinkBase):
    """map.png: every row on a top-down floor map with the camera (the last frame's) and the landmarks, drawn at
    close."""

    stage = "map"

    def __init__(self, path: Path, landmarks: list[tuple[str, float, float]], title: str) -> None:
        self.path, self.landmarks, self.title = Path(path), landmarks, title
        self.rows: list[TrackOutput] = []
        self.camera: Camera | None = None
        self.written: Path | None = None

    def write(self, frame: JobFrame) -> None:
        self.rows.extend(frame.result.rows)
        self.camera = frame.camera

    def close(self) -> None:
        if self.written is None:
            cameras = [self.camera] if self.camera is not None else []
            self.written = write_map(self.path, self.rows, cameras, self.landmarks, title=self.title)

    def outputs(self) -> dict[str, str]:
        return {"map": str(self.written)} if self.written is not None else {}


class SmoothedSink(SinkBase):
    """positions_smoothed.csv/.jsonl: the RTS smoother over each track's history, written at close."""

    stage = "smooth"

    def __init__(self, outdir: Path, tracker: Tracker, cfg: TrackConfig) -> None:
        self.outdir, self.tracker, self.cfg = Path(outdir), tracker, cfg
        self.csv_path: Path | None = None

    def write(self, frame: JobFrame) -> None:
        """Nothing per frame: the tracker keeps the history (``keep_history``)."""

    def close(self) -> None:
        if self.csv_path is None:
            with PositionsWriter(self.outdir, stem="positions_smoothed") as sw:
                sw.write(smooth_tracks(self.tracker.histories, self.cfg.process_noise, self.cfg.standing_speed))
            self.csv_path = sw.csv_path

    def outputs(self) -> dict[str, str]:
        return {"positions_smoothed": str(self.csv_path)} if self.csv_path is not None else {}


def publish_frame(publisher: Any, frame: int, time_s: float, estimates: list, captured: float | None) -> bool:
    """One frame's estimates through an :class:`occpos.fuse.mqtt.EstimatePublisher`, with the optional
    ``captured`` wall clock (s, epoch) in the message; True when the client took it (not dropped)."""
    from occpos.fuse.messages import encode_estimates

    payload = encode_estimates(publisher.camera, frame, time_s + publisher.clock_offset, estimates,
                               include_keypoints=publisher.include_keypoints, sent=_time.time(), captured=captured)
    dropped = publisher.dropped
    publisher.publish_payload(payload)
    return publisher.dropped == dropped


class PublishSink(SinkBase):
    """The per-camera estimates of each frame over MQTT (occpos-estimates/1, with ``captured``), as an edge node
    sends them. ``latency`` records capture -> message handed to the MQTT client (s): paho acknowledges messages
    in its own thread without telling the publisher which one, so the broker's acknowledgement is not timed."""

    stage = "publish"

    def __init__(self, url: str, camera: str, cfg: MqttConfig, latency: LatencySink | None = None) -> None:
        from occpos.fuse.mqtt import EstimatePublisher

        self.url = url
        self.publisher = EstimatePublisher(url, camera, cfg)
        self.latency = latency

    def write(self, frame: JobFrame) -> None:
        taken = publish_frame(self.publisher, frame.keypoints.frame, frame.keypoints.time, frame.result.estimates,
                              frame.capture_time)
        if taken and frame.capture_time is not None and self.latency is not None:
            self.latency.add(_time.time() - frame.capture_time)

    def close(self) -> None:
        self.publisher.close()

    def counts(self) -> dict:
        """sent (handed to the client), delivered (acknowledged by the broker), undelivered (lost, after close),
        dropped (the client's queue was full) and expired (older than mqtt.max_backlog_age at a reconnection:
        stale live data, not sent)."""
        p = self.publisher
        summary = getattr(self.latency, "summary_ms", None)
        lat = summary() if callable(summary) else None
        return {"url": self.url, "sent": p.sent, "delivered": p.delivered, "undelivered": p.undelivered,
                "dropped": p.dropped, "expired": p.expired, "latency_ms": lat,
                "latency_to": "handed to the MQTT client"}
