"""``/video/CAMERA``: the job's camera image with a light overlay, as MJPEG (multipart/x-mixed-replace).

The overlay (lighter than :func:`occpos.viz.overlay.annotate`, which needs the stage's estimates): per tracked
person its floor position projected into the image (a dot in the track's colour, hollow while coasting), the
2-sigma covariance ellipse on the floor and the track id. JPEG is encoded only while a client is connected,
once per new frame however many clients watch (a cache keyed by the frame's sequence number), and a client is
sent at most ``web.video_fps`` frames per second.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import cv2
import numpy as np

from occpos.camera.model import Camera
from occpos.track.tracker import TrackOutput
from occpos.viz.overlay import draw_floor_polyline, ellipse_points, track_colour

BOUNDARY = "occposframe"


@dataclass(frozen=True)
class VideoFrame:
    """The newest image of one camera and the rows to draw on it."""

    seq: int
    image: np.ndarray
    rows: tuple[TrackOutput, ...]


def draw_overlay(image: np.ndarray, camera: Camera, rows: tuple[TrackOutput, ...]) -> np.ndarray:
    """A copy of ``image`` (H, W, 3) BGR with each row's floor position, 2-sigma ellipse and id."""
    img = image.copy()
    for r in rows:
        colour = track_colour(r.track_id)
        xy = np.array([r.x, r.y])
        if not np.all(np.isfinite(xy)):
            continue
        draw_floor_polyline(img, camera, ellipse_points(xy, r.cov), colour, thickness=2)
        uv = camera.project(np.r_[xy, 0.0])[0]
        if not (np.all(np.isfinite(uv)) and np.all(np.abs(uv) < 1e5)):
            continue
        p = (int(round(uv[0])), int(round(uv[1])))
        cv2.circle(img, p, 6, colour, 2 if r.predicted else -1, cv2.LINE_AA)
        label = f"{r.track_id}{'?' if r.predicted else ''}"
        cv2.putText(img, label, (p[0] + 8, p[1] - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 3, cv2.LINE_AA)
        cv2.putText(img, label, (p[0] + 8, p[1] - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.6, colour, 1, cv2.LINE_AA)
    return img


class VideoFeed:
    """One camera's newest frame (set by the job thread) and its JPEG (encoded on demand, cached per frame)."""

    def __init__(self, camera: Camera, quality: int) -> None:
        self.camera = camera
        self.quality = quality
        self._lock = threading.Lock()         # the newest frame (job thread vs server)
        self._encode_lock = threading.Lock()  # one encoding at a time, shared by every client
        self._frame: VideoFrame | None = None
        self._jpeg: tuple[int, bytes] | None = None

    def put(self, frame: VideoFrame) -> None:
        with self._lock:
            self._frame = frame

    @property
    def seq(self) -> int:
        f = self._frame
        return f.seq if f is not None else -1

    def jpeg(self) -> tuple[int, bytes] | None:
        """(seq, JPEG bytes) of the newest frame, None before the first; encodes at most once per frame (the job
        thread's ``put`` never waits for an encoding)."""
        with self._encode_lock:
            with self._lock:
                frame, cached = self._frame, self._jpeg
            if frame is None:
                return None
            if cached is not None and cached[0] == frame.seq:
                return cached
            ok, buf = cv2.imencode(".jpg", draw_overlay(frame.image, self.camera, frame.rows),
                                   [cv2.IMWRITE_JPEG_QUALITY, self.quality])
            if not ok:  # pragma: no cover - OpenCV encodes any uint8 BGR image
                return None
            self._jpeg = (frame.seq, buf.tobytes())
            return self._jpeg


_PART_HEAD = f"--{BOUNDARY}\r\nContent-Type: image/jpeg\r\n\r\n".encode()
FIRST_BOUNDARY = _PART_HEAD  # the stream's first bytes


def mjpeg_part(jpeg: bytes) -> bytes:
    """One JPEG of the multipart stream followed by the next part's boundary and headers: a browser shows a part
    only once the next one has begun, so a frame shows at once, not when the next frame comes (a stalled camera's
    last frame stays visible). The parts carry no Content-Length (the boundary ends them)."""
    return jpeg + b"\r\n" + _PART_HEAD
