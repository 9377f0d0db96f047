"""Frame sources: the common record, statistics, bounded queue and capture thread.

Every source (:mod:`~occpos.sources.video`, :mod:`~occpos.sources.images`, :mod:`~occpos.sources.live`) opens
synchronously in its constructor (so a bad file or URL raises :class:`~occpos.errors.SourceError` at once, exit
code 4 through the CLI), then decodes in a background thread into a bounded queue:

* offline sources (files, folders; ``live=False``) never drop a frame: the capture thread blocks while the queue
  is full, so the pipeline sees every frame however slow it is;
* live sources (webcams, RTSP/HTTP streams; ``live=True``) drop the OLDEST queued frame when the queue is full, so
  the pipeline always works on the freshest frames (low latency); drops are counted in ``stats.dropped``.

Iterating a source yields :class:`Frame` objects until the source ends; an error met by the capture thread
(e.g. a live stream down longer than ``max_downtime``) is raised by the iterator after the frames captured before
it. ``close()`` (or leaving the ``with`` block) stops the thread promptly; a source iterates once.
"""

from __future__ import annotations

import contextlib
import logging
import os
import threading
import time
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np

from occpos.errors import OccposError, SourceError

log = logging.getLogger("occpos.sources")


@dataclass
class Frame:
    """One decoded frame.

    Attributes:
        index: frame number, monotonic per source (never reset by reconnects; gaps when frames are dropped).
        time: seconds. Files: the container's presentation time stamp (``index / fps`` when the container has
            none, or when ``fps`` was given explicitly). Folders: ``index / fps`` (fps 1 when unknown). Live
            sources: capture wall-clock time (``time.time()``, Unix epoch) when the frame was read.
        image: (H, W, 3) uint8 BGR, original resolution.
        source: source name (file name, folder name, ``webcam0``, URL without credentials).
        capture_time: wall clock (s, Unix epoch) the frame was captured: a live source's receive time (= ``time``),
            a file's or folder's read time (when the capture thread decoded it, before it waited in the queue);
            NaN where unknown (frames built by hand). Latencies (summary.json ``latency_ms``) start here.
    """

    index: int
    time: float
    image: np.ndarray
    source: str
    capture_time: float = float("nan")


@dataclass
class SourceStats:
    """Counters of one source (updated by the capture thread while it runs).

    Attributes:
        read: frames decoded by the capture thread.
        delivered: frames handed to the consumer by the iterator.
        dropped: frames decoded but not delivered (live sources only; always 0 for files): discarded because the
            queue was full, or stale (below).
        stale: frames dropped right after a live (re)connection because FFmpeg had buffered them while probing
            the stream (they would carry wrong wall-clock stamps); included in ``dropped``.
        late: live frames delivered more than 0.5 s after their capture (a stalled camera or network delivering
            what it had buffered): stamped with their capture time from the stream's time stamps
            (:mod:`occpos.sources.stream_clock`), not their arrival.
        reconnects: successful reconnections of a live stream after it was lost.
        gap_s: total seconds without frames while a live stream was down (last frame before the loss to the
            first frame after the reconnection), summed over all outages.
        connected: whether a live source currently has a working connection.
        corrupt: image files skipped because they are truncated or do not decode (image folders); named in
            ``corrupt_files`` and in a warning line each.
        truncated: a video file ended before the frame count its header announces (warned once).
    """

    read: int = 0
    delivered: int = 0
    dropped: int = 0
    stale: int = 0
    late: int = 0
    reconnects: int = 0
    gap_s: float = 0.0
    connected: bool = True
    corrupt: int = 0
    corrupt_files: list[str] = field(default_factory=list)
    truncated: bool = False


class _FrameQueue:
    """Bounded FIFO of frames: blocking puts (offline) or drop-oldest puts (live); closable from any thread."""

    def __init__(self, maxsize: int) -> None:
        self._items: deque[Frame] = deque()
        self._maxsize = maxsize
        self._cond = threading.Condition()
        self._finished = False  # producer is done: get() returns None once empty
        self._closed = False  # consumer gave up: put() returns False, get() returns None

    def put(self, item: Frame, drop_oldest: bool) -> tuple[bool, int]:
        """Queue ``item``; returns (accepted, number of frames dropped to make room)."""
        with self._cond:
            dropped = 0
            if drop_oldest:
                while len(self._items) >= self._maxsize:
                    self._items.popleft()
                    dropped += 1
            else:
                while len(self._items) >= self._maxsize and not self._closed:
                    self._cond.wait(0.2)
            if self._closed:
                return False, dropped
            self._items.append(item)
            self._cond.notify_all()
            return True, dropped

    def get(self) -> Frame | None:
        """The oldest frame, waiting for one; None once the producer finished and the queue is empty."""
        with self._cond:
            while not self._items and not self._finished and not self._closed:
                self._cond.wait(0.2)  # timed so Ctrl-C is handled promptly in the main thread
            if self._closed or not self._items:
                return None
            item = self._items.popleft()
            self._cond.notify_all()
            return item

    def finish(self) -> None:
        with self._cond:
            self._finished = True
            self._cond.notify_all()

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._items.clear()
            self._cond.notify_all()


class FrameSource:
    """Base class: context manager and iterable of :class:`Frame` (threaded capture, bounded queue).

    Subclasses open their input in ``__init__``, set ``name``, ``size``, ``fps``, ``frame_count``, then call
    :meth:`_start`. The capture thread calls :meth:`_next` until it returns None, then :meth:`_release`.

    Attributes:
        name: source name, also put in every frame.
        size: (width, height) pixels of the frames.
        fps: nominal frame rate in frames/s, or None when unknown.
        frame_count: number of frames for files/folders (container's count for videos), None for live sources.
        live: True when frames are dropped oldest-first on a full queue and timestamps are wall-clock.
        stats: :class:`SourceStats`.
    """

    name: str = ""
    size: tuple[int, int] = (0, 0)
    fps: float | None = None
    frame_count: int | None = None
    live: bool = False

    def __init__(self, queue_size: int = 8) -> None:
        if queue_size < 1:
            raise SourceError(f"queue_size: expected a positive number of frames, got {queue_size}")
        self.stats = SourceStats()
        self._queue = _FrameQueue(queue_size)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._error: OccposError | None = None
        self._index = 0
        self._iterated = False

    # -- subclass interface -------------------------------------------------------------------------------
    def _next(self) -> tuple[np.ndarray, float] | None:
        """Capture thread: the next (image (H, W, 3) uint8 BGR, time s), or None at the end. May raise."""
        raise NotImplementedError

    def _release(self) -> None:
        """Capture thread: free the underlying capture (called once, at the end of the thread)."""

    # -- machinery ----------------------------------------------------------------------------------------
    def _start(self) -> None:
        self._thread = threading.Thread(target=self._run, name=f"occpos-capture-{self.name}", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                item = self._next()
                if item is None:
                    break
                image, t = item
                captured = float(t) if self.live else wall_clock()  # live: stamped at receipt by _next
                frame = Frame(self._index, float(t), image, self.name, captured)
                self._index += 1
                self.stats.read += 1
                accepted, dropped = self._queue.put(frame, drop_oldest=self.live)
                self.stats.dropped += dropped
                if not accepted:
                    break
        except OccposError as exc:
            self._error = exc
        except Exception as exc:  # a decoder/driver bug must not die silently in a thread
            log.exception("%s: capture thread failed", self.name)
            self._error = SourceError(f"{self.name}: capture failed: {type(exc).__name__}: {exc}")
        finally:
            try:
                self._release()
            finally:
                self._queue.finish()

    def __iter__(self) -> Iterator[Frame]:
        if self._iterated:
            raise SourceError(f"{self.name}: a frame source can be iterated only once; open it again")
        self._iterated = True
        return self._frames()

    def _frames(self) -> Iterator[Frame]:
        while True:
            frame = self._queue.get()
            if frame is None:
                break
            self.stats.delivered += 1
            yield frame
        if self._error is not None and not self._stop.is_set():
            raise self._error

    def close(self, timeout: float = 2.0) -> None:
        """Stop the capture thread (waits up to ``timeout`` s for it; it is a daemon thread either way)."""
        self._stop.set()
        self._queue.close()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout)

    def __enter__(self) -> FrameSource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:  # best effort: never leave a capture thread running on a forgotten source
        try:
            self._stop.set()
            self._queue.close()
        except Exception:
            pass

    def __repr__(self) -> str:
        w, h = self.size
        kind = "live" if self.live else "offline"
        return f"{type(self).__name__}({self.name!r}, {w}x{h}, fps={self.fps}, {kind})"


@contextlib.contextmanager
def quiet_opencv() -> Iterator[None]:
    """Silence OpenCV's and FFmpeg's own stderr lines while opening a capture: occpos reports the failure in one
    line of its own. ``OCCPOS_DEBUG=1`` (or any OPENCV_FFMPEG_LOGLEVEL / OPENCV_LOG_LEVEL the user set) keeps them.
    """
    import cv2

    if os.environ.get("OCCPOS_DEBUG") or "OPENCV_LOG_LEVEL" in os.environ:
        yield
        return
    if "OPENCV_FFMPEG_LOGLEVEL" not in os.environ and "OPENCV_FFMPEG_DEBUG" not in os.environ:
        os.environ["OPENCV_FFMPEG_LOGLEVEL"] = "-8"  # AV_LOG_QUIET; read when OpenCV first initialises FFmpeg
    logging_api = cv2.utils.logging
    previous = logging_api.getLogLevel()
    logging_api.setLogLevel(logging_api.LOG_LEVEL_SILENT)
    try:
        yield
    finally:
        logging_api.setLogLevel(previous)


def wall_clock() -> float:
    """Capture timestamp of live frames: Unix time in seconds (synchronise cameras' clocks with NTP/PTP)."""
    return time.time()
