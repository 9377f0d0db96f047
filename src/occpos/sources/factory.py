"""``open_source``: one entry point from a source spec (CLI argument) to a :class:`FrameSource`.

Source specs, tried in this order:

=====================================  ==========================================================================
``3`` or ``"3"``                       webcam index 3 (an existing file or folder named ``3`` wins over it)
``rtsp://``, ``rtsps://``, ``rtmp://`` live network stream (:mod:`occpos.sources.live`)
``http://``, ``https://``              live stream, unless the server sends a finite video (frame count in the
                                       container): then it is read like a file, every frame, pts timestamps
``file://PATH``, a video file path     video file (:mod:`occpos.sources.video`)
a folder, a glob, an image file        image sequence in natural order (:mod:`occpos.sources.images`)
=====================================  ==========================================================================

``live`` (videos and streams; image sequences ignore it) overrides the automatic choice of the queue policy
(True: drop the oldest frame when full, wall-clock timestamps; False: never drop). All failures to open raise
:class:`~occpos.errors.SourceError` (exit code 4).
"""

from __future__ import annotations

from pathlib import Path
from urllib.parse import unquote, urlsplit

from occpos.errors import SourceError
from occpos.sources.base import FrameSource
from occpos.sources.images import IMAGE_EXTENSIONS, ImageFolderSource, is_glob
from occpos.sources.live import URL_SCHEMES, LiveSource, diagnose_url, is_url, open_stream_capture, redact
from occpos.sources.video import VideoFileSource, _prop_count

# FFmpeg's RTSP demuxer 'rtsp_transport' values (FFmpeg documentation, "rtsp" protocol options); '' = FFmpeg's
# default (UDP first, then TCP).
RTSP_TRANSPORTS = ("tcp", "udp", "udp_multicast", "http", "https", "")


def open_source(spec: str | int | Path, *, queue_size: int = 8, live: bool | None = None, reconnect: bool = True,
                fps: float | None = None, max_downtime: float | None = None, reconnect_min: float = 0.5,
                reconnect_max: float = 1.0, open_timeout: float = 10.0, read_timeout: float = 5.0,
                rtsp_transport: str = "tcp", name: str | None = None,
                live_queue_size: int | None = None) -> FrameSource:
    """Open a frame source (see the module docstring for the specs).

    Args:
        spec: video file, image folder / glob / file, webcam index (int or digits), or stream URL.
        queue_size: frames buffered between the capture thread and the consumer.
        live: force the live (drop-oldest, wall-clock) or offline (never drop) policy; None = from the spec.
        reconnect: live sources reopen a lost stream with backoff (False: the iteration ends at the first loss).
        fps: frames/s. Files: overrides the header rate, times = index / fps. Folders: times = index / fps.
            Webcams: requested capture rate.
        max_downtime: s; a live source down this long ends the iteration with SourceError (None = retry forever).
        reconnect_min, reconnect_max: s; first reconnection delay, doubled after each failure up to the max
            (1 s: a returning camera delivers again within ~1 s + ~0.7 s RTSP open + 0.5 s settling).
        open_timeout, read_timeout: s; network stream timeouts (a read that waits longer counts as a loss).
        rtsp_transport: 'tcp' (default, no packet loss on busy networks) or 'udp' (ignored when the environment
            variable OPENCV_FFMPEG_CAPTURE_OPTIONS is set).
        name: source name put in frames (default: file name, folder name, ``webcamN`` or the redacted URL).
        live_queue_size: frames buffered for a live source (webcam, stream) instead of ``queue_size``; 1 = only
            the newest frame waits, so a consumer that is behind always gets the freshest one (lowest latency).
    """
    live_kw = dict(queue_size=live_queue_size or queue_size, fps=fps, reconnect=reconnect, max_downtime=max_downtime,
                   reconnect_min=reconnect_min, reconnect_max=reconnect_max, open_timeout=open_timeout,
                   read_timeout=read_timeout, rtsp_transport=rtsp_transport, name=name,
                   drop_oldest=live is not False)
    if rtsp_transport not in RTSP_TRANSPORTS:
        raise SourceError(f"rtsp_transport: expected one of {', '.join(map(repr, RTSP_TRANSPORTS))}, "
                          f"got {rtsp_transport!r}")
    if isinstance(spec, bool):
        raise SourceError(f"source: expected a file, folder, glob, webcam index or URL, got {spec!r}")
    if isinstance(spec, int):
        if spec < 0:
            raise SourceError(f"source: webcam index must be >= 0, got {spec}")
        return LiveSource(spec, **live_kw)
    text = str(spec).strip()
    if not text:
        raise SourceError("source: empty source spec (expected a file, folder, glob, webcam index or URL)")
    if text.isdigit() and not Path(text).exists():
        return LiveSource(int(text), **live_kw)
    if is_url(text):
        scheme = urlsplit(text).scheme.lower()
        if scheme == "file":
            text = unquote(urlsplit(text).path)
        elif scheme not in URL_SCHEMES:
            raise SourceError(f"{redact(text)}: unsupported URL scheme '{scheme}' (expected "
                              f"{', '.join(s + '://' for s in URL_SCHEMES)} or file://)")
        elif scheme in ("http", "https") and live is not True:
            return _open_http(text, live_kw, queue_size)
        else:
            return LiveSource(text, **live_kw)
    path = Path(text)
    if is_glob(text) or path.is_dir() or (path.is_file() and path.suffix.lower() in IMAGE_EXTENSIONS):
        return ImageFolderSource(text, queue_size=queue_size, fps=fps, name=name)
    if not path.exists():
        raise SourceError(f"{path}: no such file or folder (expected a video file, image folder, glob, webcam "
                          "index or rtsp:// / http:// URL)")
    return VideoFileSource(path, queue_size=queue_size, fps=fps, live=bool(live), name=name)


def _open_http(url: str, live_kw: dict, queue_size: int) -> FrameSource:
    """HTTP(S): a finite video (the container knows its frame count) is a file (``queue_size`` frames, never
    dropped), anything else a live stream (``live_kw``)."""
    import cv2

    cap = open_stream_capture(url, live_kw["open_timeout"], live_kw["read_timeout"], live_kw["rtsp_transport"])
    if cap is None:
        raise SourceError(f"{redact(url)}: cannot open the stream: {diagnose_url(url)}")
    if _prop_count(cap.get(cv2.CAP_PROP_FRAME_COUNT)) is not None:
        return VideoFileSource(url, queue_size=queue_size, fps=live_kw["fps"], live=False,
                               name=live_kw["name"] or redact(url), capture=cap)
    return LiveSource(url, capture=cap, **live_kw)
