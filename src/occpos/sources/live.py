"""Live sources: webcams (device index) and network streams (``rtsp://``, ``rtsps://``, ``http(s)://`` URLs).

Source specs: ``0`` (or the string ``"0"``) = first webcam (V4L2 on Linux); ``rtsp://[user:pass@]host[:port]/path``;
``http://host:port/stream.mjpg`` (MJPEG or any stream FFmpeg reads). Credentials never appear in names, logs or
error messages.

Behaviour (chosen for machine-safety users: a camera that drops out must come back without a restart, and an
outage must be visible):

* frames are stamped with the capture wall clock (``time.time()``) as they are read; the queue drops the OLDEST
  frame when the consumer falls behind (``stats.dropped``), keeping latency at most ``queue_size`` frames;
* the FIRST connection must succeed: a wrong URL, refused connection, unknown host or a stream that yields no
  decodable frame within ``open_timeout`` raises :class:`~occpos.errors.SourceError` (exit 4) at once;
* after a loss (read failure, or no frame for ``read_timeout`` seconds) the stream is reopened with exponential
  backoff (``reconnect_min`` doubling up to ``reconnect_max`` seconds). Each loss and each reconnection is logged
  (logger ``occpos.sources``, WARNING) with the gap; ``stats.reconnects`` and ``stats.gap_s`` (last frame before
  the loss to the first frame delivered after it) count them, and frame indices keep increasing (the gap shows
  in ``Frame.time``, not in ``Frame.index``);
* by default it retries FOREVER (``max_downtime=None``): a safety system should recover when the camera returns,
  and the outage is visible to the consumer through ``stats.connected`` and the missing frames. With
  ``max_downtime`` set, a stream down longer than that ends the iteration with a SourceError (so a supervisor
  can raise an alarm and exit 4); ``reconnect=False`` ends the iteration cleanly at the first loss;
* a stream whose resolution changes across a reconnection raises SourceError (the calibration no longer holds).

* a frame that arrives late (a stalled camera or network delivering what it had buffered) keeps the capture time
  its stream time stamp gives (:class:`~occpos.sources.stream_clock.StreamClock`), not its arrival time, so its
  age shows in the latency; more than 0.5 s late is counted in ``stats.late`` and warned;
* after each (re)connection the frames FFmpeg buffered while probing the stream (~0.5 s, read back-to-back)
  are dropped as stale (``stats.stale``, also in ``stats.dropped``) so that every delivered frame's wall-clock
  stamp is close to its capture time (live policy only; ``live=False`` delivers them).

Known limit: a frozen stream (connection open, no data) is noticed after ``read_timeout`` plus FFmpeg's and the
decoder's delay (~3 s measured with ``read_timeout=1``).
"""

from __future__ import annotations

import os
import re
import socket
import time
from urllib.parse import urlsplit

import numpy as np

from occpos.errors import SourceError
from occpos.sources.base import FrameSource, log, quiet_opencv, wall_clock
from occpos.sources.stream_clock import StreamClock

URL_SCHEMES = ("rtsp", "rtsps", "rtmp", "http", "https")
_FFMPEG_OPTIONS_ENV = "OPENCV_FFMPEG_CAPTURE_OPTIONS"


def is_url(spec: str) -> bool:
    return re.match(r"^[a-zA-Z][a-zA-Z0-9+.-]*://", spec) is not None


def redact(url: str) -> str:
    """The URL without ``user:password@`` (for names, logs and error messages)."""
    return re.sub(r"^([a-zA-Z][a-zA-Z0-9+.-]*://)[^/@]*@", r"\1", url)


_OUR_OPTIONS: list[str] = []  # the value this module last put in the environment (so the user's own wins)


def _set_ffmpeg_options(rtsp_transport: str, probe_s: float) -> None:
    """OpenCV reads FFmpeg options from an environment variable at open time; a user-set value wins.

    ``analyzeduration`` (microseconds) bounds FFmpeg's stream probing: its 5 s default made each RTSP (re)connect
    take ~2.0 s here; 0.5 s gives ~0.7 s (measured on the test RTSP server, 320x240 H.264).
    """
    current = os.environ.get(_FFMPEG_OPTIONS_ENV)
    if current is not None and current not in _OUR_OPTIONS:
        return
    opts = [f"analyzeduration;{int(probe_s * 1e6)}"]
    if rtsp_transport:
        opts.insert(0, f"rtsp_transport;{rtsp_transport}")
    value = "|".join(opts)
    os.environ[_FFMPEG_OPTIONS_ENV] = value
    _OUR_OPTIONS.append(value)


def open_stream_capture(url: str, open_timeout: float, read_timeout: float, rtsp_transport: str = "tcp",
                        probe_s: float = 0.5):
    """A ``cv2.VideoCapture`` of ``url`` with FFmpeg and explicit timeouts (s), or None when it cannot open."""
    import cv2

    _set_ffmpeg_options(rtsp_transport, probe_s)
    params = [cv2.CAP_PROP_OPEN_TIMEOUT_MSEC, int(open_timeout * 1000),
              cv2.CAP_PROP_READ_TIMEOUT_MSEC, int(read_timeout * 1000)]
    with quiet_opencv():
        cap = cv2.VideoCapture(url, cv2.CAP_FFMPEG, params)
    if not cap.isOpened():
        cap.release()
        return None
    return cap


def diagnose_url(url: str, timeout: float = 2.0) -> str:
    """Why a URL may not open, in a few words (DNS, TCP connect), for the error message."""
    parts = urlsplit(url)
    host = parts.hostname
    if not host:
        return "no host in the URL"
    default_ports = {"rtsp": 554, "rtsps": 322, "rtmp": 1935, "http": 80, "https": 443}
    try:
        port = parts.port or default_ports.get(parts.scheme.lower(), 80)
    except ValueError:
        return "invalid port in the URL"
    try:
        with socket.create_connection((host, port), timeout=timeout):
            pass
    except socket.gaierror:
        return f"unknown host '{host}'"
    except ConnectionRefusedError:
        return f"connection refused by {host}:{port} (no server listening)"
    except TimeoutError:
        return f"no answer from {host}:{port} within {timeout:g} s"
    except OSError as exc:
        return f"cannot reach {host}:{port} ({exc.strerror or exc})"
    return f"{host}:{port} accepts connections but the stream did not open (wrong path, codec or credentials?)"


class LiveSource(FrameSource):
    """A webcam or network stream with wall-clock timestamps, drop-oldest queue and reconnection."""

    def __init__(self, spec: str | int, *, queue_size: int = 8, fps: float | None = None, reconnect: bool = True,
                 max_downtime: float | None = None, reconnect_min: float = 0.5, reconnect_max: float = 1.0,
                 open_timeout: float = 10.0, read_timeout: float = 5.0, rtsp_transport: str = "tcp",
                 drop_oldest: bool = True, name: str | None = None, capture=None) -> None:
        super().__init__(queue_size)
        self.live = bool(drop_oldest)  # False: never drop (block the reader), e.g. to record every frame
        self.spec = spec
        self.reconnect = reconnect
        if max_downtime is not None and not max_downtime > 0:
            raise SourceError(f"max_downtime: expected a positive number of seconds or None, got {max_downtime}")
        if not (0 < reconnect_min <= reconnect_max):
            raise SourceError(f"reconnect_min/reconnect_max: expected 0 < min <= max seconds, got "
                              f"{reconnect_min}/{reconnect_max}")
        self.max_downtime = max_downtime
        self.reconnect_min, self.reconnect_max = float(reconnect_min), float(reconnect_max)
        self.open_timeout, self.read_timeout = float(open_timeout), float(read_timeout)
        self.rtsp_transport = rtsp_transport
        self._requested_fps = fps
        self.name = name or (f"webcam{spec}" if isinstance(spec, int) else redact(str(spec)))
        self.frame_count = None
        cap = capture if capture is not None else self._open_capture()
        if cap is None:
            raise SourceError(self._open_failure())
        ok, first = cap.read()
        if not ok or first is None:
            cap.release()
            raise SourceError(f"{self.name}: connected but no frame could be decoded within {self.read_timeout:g} s "
                              "(unsupported codec, no video track, or the stream is stalled)")
        self._cap = cap
        self.size = (int(first.shape[1]), int(first.shape[0]))
        self.fps = self._read_fps(cap)
        self._pending: np.ndarray | None = None
        self._pending_pts = float("nan")
        self._clock = StreamClock()
        self._late_run = 0
        self._resume_attempt = 0
        self._connected(first, self._pts(cap))
        self._last_frame = time.monotonic()
        self._start()

    # -- opening ------------------------------------------------------------------------------------------
    def _open_capture(self):
        import cv2

        if isinstance(self.spec, int):
            with quiet_opencv():
                cap = cv2.VideoCapture(self.spec)
            if not cap.isOpened():
                cap.release()
                return None
            if self._requested_fps:
                cap.set(cv2.CAP_PROP_FPS, float(self._requested_fps))
            return cap
        return open_stream_capture(str(self.spec), self.open_timeout, self.read_timeout, self.rtsp_transport)

    def _open_failure(self) -> str:
        if isinstance(self.spec, int):
            return f"{self.name}: cannot open webcam {self.spec} (no such device, no permission, or it is in use)"
        return f"{self.name}: cannot open the stream: {diagnose_url(str(self.spec))}"

    def _read_fps(self, cap) -> float | None:
        import cv2

        fps = cap.get(cv2.CAP_PROP_FPS)
        if 0 < fps < 1000:
            return float(fps)
        return float(self._requested_fps) if self._requested_fps else None

    @staticmethod
    def _to_bgr(image: np.ndarray) -> np.ndarray:
        import cv2

        return cv2.cvtColor(image, cv2.COLOR_GRAY2BGR) if image.ndim == 2 else image

    # -- capture thread -----------------------------------------------------------------------------------
    def _stale(self, t_read: float, first_of_connection: bool) -> bool:
        """Settling after a (re)connection: is the frame just read one FFmpeg had buffered (to drop)?

        While probing a new stream FFmpeg buffers ``analyzeduration`` (0.5 s) of frames; they are then read
        back-to-back (measured here: 8 frames at 0 ms intervals on a 15 fps stream, then 66 ms intervals) and
        would all get nearly the same wall-clock stamp although they were captured 0.5 s apart. Frames read
        less than half a frame period after the previous one are dropped (counted in stats.dropped and
        stats.stale) until the first one that had to be waited for, i.e. a live frame; at most 2 s worth.
        """
        if not self._settling:
            return False
        period = 1.0 / (self.fps or 30.0)
        interval = t_read - self._prev_read
        self._prev_read = t_read
        if (first_of_connection or interval < 0.5 * period) and self._settle_count < 2.0 / period:
            self._settle_count += 1
            self.stats.read += 1
            self.stats.dropped += 1
            self.stats.stale += 1
            return True
        self._settling = False
        return False

    @staticmethod
    def _pts(cap) -> float:  # noqa: ANN001 - cv2.VideoCapture or a test double
        """The stream time stamp (s) of the frame just read, NaN where the capture has none."""
        import cv2

        try:
            return float(cap.get(cv2.CAP_PROP_POS_MSEC)) / 1000.0
        except Exception:  # a capture double without get(), a driver without the property
            return float("nan")

    def _connected(self, image: np.ndarray, pts: float) -> None:
        """A (re)connection's first frame: keep it pending and start settling (live policy only); a new stream
        time line."""
        self._pending, self._pending_pts = self._to_bgr(image), pts
        self._clock.reset()
        self._settling, self._settle_count = self.live, 0
        self._prev_read = time.monotonic()

    def _next(self) -> tuple[np.ndarray, float] | None:
        while not self._stop.is_set():
            if self._cap is None and not self._reconnect():
                return None
            if self._pending is not None:
                image, self._pending = self._pending, None
                if self._stale(self._prev_read, True):
                    continue
                return self._deliver(image, self._pending_pts)
            ok, image = self._cap.read()
            if ok and image is not None:
                if self._stale(time.monotonic(), False):
                    continue
                return self._deliver(self._to_bgr(image), self._pts(self._cap))
            self._cap.release()
            self._cap = None
            self.stats.connected = False
            if not self.reconnect:
                log.warning("%s: stream ended or lost after frame %d; not reconnecting (reconnect off)",
                            self.name, self._index - 1)
                return None
            log.warning("%s: stream lost after frame %d; reconnecting", self.name, self._index - 1)
        return None

    def _deliver(self, image: np.ndarray, pts: float) -> tuple[np.ndarray, float]:
        """(image, capture wall clock s): the stream clock's stamp (its arrival time where the stream has none)."""
        now = time.monotonic()
        if self._resume_attempt:
            gap = now - self._last_frame
            self.stats.gap_s += gap
            log.warning("%s: reconnected (attempt %d); %.2f s without frames", self.name, self._resume_attempt, gap)
            self._resume_attempt = 0
        self._last_frame = now
        arrived = wall_clock()
        captured, late = self._clock.stamp(pts, arrived)
        if late:
            self.stats.late += 1
            if not self._late_run:
                log.warning("%s: frames arrive late (this one was captured %.2f s before it arrived): stamped with "
                            "their capture time", self.name, arrived - captured)
        self._late_run = self._late_run + 1 if late else 0
        return image, captured

    def _reconnect(self) -> bool:
        """Reopen with exponential backoff until a frame arrives (True), close() (False) or max_downtime."""
        delay, attempt = self.reconnect_min, 0
        while not self._stop.is_set():
            down = time.monotonic() - self._last_frame
            if self.max_downtime is not None and down >= self.max_downtime:
                raise SourceError(f"{self.name}: no frames for {down:.1f} s (max_downtime {self.max_downtime:g} s, "
                                  f"{attempt} reconnection attempts); giving up")
            attempt += 1
            cap = self._open_capture()
            if cap is not None:
                ok, image = cap.read()
                if ok and image is not None:
                    size = (int(image.shape[1]), int(image.shape[0]))
                    if size != self.size:
                        cap.release()
                        raise SourceError(f"{self.name}: resolution changed from {self.size[0]}x{self.size[1]} to "
                                          f"{size[0]}x{size[1]} after reconnecting; the calibration no longer "
                                          "matches")
                    self.stats.reconnects += 1
                    self.stats.connected = True
                    self._resume_attempt = attempt  # the gap is logged and counted at the first delivered frame
                    self._cap = cap
                    self._connected(image, self._pts(cap))
                    return True
                cap.release()
            wait = delay
            if self.max_downtime is not None:
                wait = max(0.0, min(wait, self.max_downtime - (time.monotonic() - self._last_frame)))
            log.info("%s: reconnection attempt %d failed; next in %.2f s", self.name, attempt, wait)
            if self._stop.wait(wait):
                return False
            delay = min(2.0 * delay, self.reconnect_max)
        return False

    def _release(self) -> None:
        if self._cap is not None:
            self._cap.release()
            self._cap = None
