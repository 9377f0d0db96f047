"""open_source: which reader a spec selects, and the errors of specs that name nothing."""

from __future__ import annotations

import cv2
import pytest

from occpos.errors import SourceError
from occpos.sources import Frame, FrameSource, SourceStats, open_source
from occpos.sources.images import ImageFolderSource
from occpos.sources.live import is_url
from occpos.sources.video import VideoFileSource
from sources_media import frame_image, write_mjpeg_avi


def test_contract_names_are_exported():
    assert all(obj is not None for obj in (Frame, FrameSource, SourceStats, open_source))
    assert set(SourceStats().__dict__) >= {"read", "dropped", "reconnects", "gap_s"}


def test_file_path_url_and_options(tmp_path):
    path = write_mjpeg_avi(tmp_path / "my clip.avi", 3)
    for spec in (path, str(path), f"file://{path.as_posix().replace(' ', '%20')}"):
        with open_source(spec, name="cam1", queue_size=1) as src:
            assert isinstance(src, VideoFileSource)
            assert [f.source for f in src] == ["cam1"] * 3


def test_folder_named_like_a_webcam_index_wins(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "0").mkdir()
    cv2.imwrite(str(tmp_path / "0" / "a.png"), frame_image(0))
    with open_source("0") as src:
        assert isinstance(src, ImageFolderSource)


@pytest.mark.parametrize("spec, pattern", [
    ("", "empty source spec"),
    ("   ", "empty source spec"),
    (True, "expected a file, folder"),
    (-1, "webcam index must be >= 0"),
    ("ftp://example.com/video.avi", "unsupported URL scheme 'ftp'"),
    ("definitely/not/here.mp4", "no such file or folder"),
])
def test_bad_specs(spec, pattern):
    with pytest.raises(SourceError, match=pattern):
        open_source(spec)


def test_bad_rtsp_transport(tmp_path):
    with pytest.raises(SourceError, match="rtsp_transport: expected one of"):
        open_source(write_mjpeg_avi(tmp_path / "a.avi", 1), rtsp_transport="quic")


def test_is_url():
    assert is_url("rtsp://h/p") and is_url("HTTP://h") and is_url("file:///x")
    assert not is_url("C:/videos/a.avi") and not is_url("frames/*.png") and not is_url("0")


def test_live_queue_size_applies_to_live_sources_only(tmp_path):
    """``live_queue_size`` (track's pose.live_queue_size): a live stream keeps only that many frames when the
    consumer is behind (the newest: capture times rise, older frames dropped); files keep ``queue_size`` and
    never drop."""
    import time

    from sources_http import LoopbackHttp

    with LoopbackHttp(mjpeg=True, fps=40) as server, \
            open_source(server.url("stream.mjpg"), queue_size=8, live_queue_size=1, open_timeout=5) as src:
        it = iter(src)
        first = next(it)
        time.sleep(0.5)  # behind by ~20 frames: only the newest one waits
        second = next(it)
        assert src._queue._maxsize == 1 and second.index - first.index > 5 and src.stats.dropped - src.stats.stale > 5
        assert first.capture_time < second.capture_time <= time.time()
    path = write_mjpeg_avi(tmp_path / "clip.avi", 3)
    with open_source(path, queue_size=2, live_queue_size=1) as src:
        frames = list(src)
        assert src._queue._maxsize == 2 and len(frames) == 3 and src.stats.dropped == 0
        assert all(f.capture_time <= time.time() for f in frames)
