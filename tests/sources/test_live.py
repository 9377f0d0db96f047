"""Live sources against real servers on loopback: GStreamer RTSP (stop/restart -> reconnect) and HTTP MJPEG."""

from __future__ import annotations

import logging
import signal
import threading
import time

import numpy as np
import pytest
from sources_http import LoopbackHttp

from occpos.errors import SourceError
from occpos.sources import open_source
from occpos.sources.live import LiveSource, redact
from occpos.sources.video import VideoFileSource
from sources_media import decode_index, write_mjpeg_avi

FAST = dict(reconnect_min=0.1, reconnect_max=0.5, open_timeout=5.0, read_timeout=3.0)


class Collector:
    """Consume a source in a thread, recording (index, time, image shape) of every frame."""

    def __init__(self, src, delay: float = 0.0) -> None:
        self.src, self.delay, self.frames, self.error = src, delay, [], None
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self):
        try:
            for f in self.src:
                self.frames.append((f.index, f.time, f.image.shape))
                if self.delay:
                    time.sleep(self.delay)
        except SourceError as exc:
            self.error = exc

    def wait_for(self, cond, timeout: float, what: str):
        deadline = time.monotonic() + timeout
        while not cond():
            if time.monotonic() > deadline:
                raise AssertionError(f"timed out waiting for {what}; stats {self.src.stats}")
            time.sleep(0.02)


def test_rtsp_frames_arrive_and_survive_a_server_restart(rtsp_server, caplog):
    caplog.set_level(logging.WARNING, logger="occpos.sources")
    t_open = time.time()
    src = open_source(rtsp_server.url, queue_size=64, **FAST)  # roomy: no drops even on a loaded machine
    assert isinstance(src, LiveSource) and src.live and src.frame_count is None
    assert src.size == (320, 240)
    c = Collector(src)
    try:
        c.wait_for(lambda: len(c.frames) >= 10, 10, "first frames")
        rtsp_server.stop()
        c.wait_for(lambda: not src.stats.connected, 10, "the loss to be noticed")
        n_before = len(c.frames)
        time.sleep(0.5)  # the reader retries against a closed port meanwhile
        rtsp_server.start()
        c.wait_for(lambda: src.stats.reconnects >= 1 and len(c.frames) >= n_before + 10, 15, "reconnection")
    finally:
        src.close()
    c.thread.join(3)
    assert not c.thread.is_alive() and c.error is None
    idx = [i for i, _, _ in c.frames]
    times = [t for _, t, _ in c.frames]
    assert idx == sorted(idx) and len(set(idx)) == len(idx)  # monotonic across the reconnection
    assert src.stats.dropped == src.stats.stale > 0  # only the frames buffered at each (re)connection
    assert idx[n_before] == idx[n_before - 1] + 1  # no reset, no hole
    assert all(shape == (240, 320, 3) for _, _, shape in c.frames)
    assert t_open <= times[0] and times[-1] <= time.time() and times == sorted(times)  # wall clock
    gap = times[n_before] - times[n_before - 1]
    assert gap > 0.5  # the outage shows in the timestamps
    assert src.stats.reconnects == 1
    assert src.stats.gap_s == pytest.approx(gap, abs=0.05)
    # no burst of buffered frames stamped at once after the (re)connections: 15 fps = 67 ms apart
    for start in (0, n_before):
        steps = np.diff(times[start:start + 6])
        assert np.median(steps) > 0.5 / 15, steps
    text = caplog.text
    assert "stream lost" in text and "reconnected (attempt" in text


def test_rtsp_stalled_server_is_detected_and_recovered(rtsp_server):
    """A frozen camera (connection open, no data): the read timeout turns it into a loss, then a reconnection."""
    src = open_source(rtsp_server.url, **dict(FAST, read_timeout=1.0, open_timeout=1.5))
    c = Collector(src)
    try:
        c.wait_for(lambda: len(c.frames) >= 5, 10, "frames")
        rtsp_server.proc.send_signal(signal.SIGSTOP)  # the server freezes; its TCP connection stays open
        t_stop = time.monotonic()
        c.wait_for(lambda: not src.stats.connected, 8, "the stall to be noticed")
        stall_noticed = time.monotonic() - t_stop
        rtsp_server.proc.send_signal(signal.SIGCONT)
        c.wait_for(lambda: src.stats.reconnects >= 1, 10, "reconnection after the stall")
    finally:
        src.close()
    assert stall_noticed < 6.0  # measured ~3 s with read_timeout 1 s (FFmpeg/decoder delay on top)
    idx = [i for i, _, _ in c.frames]
    assert idx == sorted(idx) and len(set(idx)) == len(idx)


def test_rtsp_serves_a_video_file(tmp_path, rtsp_video_server):
    """The helper other tests use to stream a real video (e.g. PETS) over RTSP: played once per client."""
    server = rtsp_video_server(write_mjpeg_avi(tmp_path / "clip.avi", 20, fps=20.0, size=(96, 64)))
    with open_source(server.url, reconnect=False, live=False, **FAST) as src:
        assert not src.live and src.size == (96, 64)
        frames = list(src)
    assert 15 <= len(frames) <= 20  # the very first frames may precede the first keyframe the client sees
    assert [f.index for f in frames] == list(range(len(frames)))


def test_rtsp_drops_oldest_for_a_slow_consumer(rtsp_server):
    src = open_source(rtsp_server.url, queue_size=2, **FAST)
    c = Collector(src, delay=0.25)  # 4 fps consumer, 15 fps stream
    try:
        c.wait_for(lambda: len(c.frames) >= 6, 10, "frames")
    finally:
        src.close()
    c.thread.join(3)
    assert src.stats.dropped > 0
    idx = [i for i, _, _ in c.frames]
    assert max(b - a for a, b in zip(idx, idx[1:], strict=False)) > 1  # frames skipped, not delayed
    assert src.stats.read >= src.stats.delivered + src.stats.dropped - 2


def test_rtsp_max_downtime_ends_with_a_source_error(rtsp_server):
    src = open_source(rtsp_server.url, max_downtime=1.5, **FAST)
    c = Collector(src)
    c.wait_for(lambda: len(c.frames) >= 3, 10, "frames")
    rtsp_server.stop()
    c.thread.join(10)
    src.close()
    assert isinstance(c.error, SourceError) and "max_downtime 1.5 s" in str(c.error)
    assert c.error.exit_code == 4


def test_close_while_reconnecting_is_prompt(rtsp_server):
    src = open_source(rtsp_server.url, **dict(FAST, reconnect_min=2.0, reconnect_max=5.0))
    c = Collector(src)
    c.wait_for(lambda: len(c.frames) >= 3, 10, "frames")
    rtsp_server.stop()
    c.wait_for(lambda: not src.stats.connected, 10, "the loss to be noticed")
    time.sleep(0.3)  # now inside the backoff wait
    t0 = time.monotonic()
    src.close()
    c.thread.join(3)
    assert time.monotonic() - t0 < 1.0
    assert not src._thread.is_alive() and not c.thread.is_alive() and c.error is None


def test_rtsp_without_reconnect_ends_cleanly(rtsp_server):
    src = open_source(rtsp_server.url, reconnect=False, **FAST)
    c = Collector(src)
    c.wait_for(lambda: len(c.frames) >= 3, 10, "frames")
    rtsp_server.stop()
    c.thread.join(10)
    src.close()
    assert not c.thread.is_alive() and c.error is None and src.stats.reconnects == 0


def test_rtsp_wrong_path_and_refused_port(rtsp_server):
    with pytest.raises(SourceError, match="accepts connections but the stream did not open"):
        open_source(rtsp_server.url.replace("/test", "/nope"), **FAST)
    rtsp_server.stop()
    with pytest.raises(SourceError, match="connection refused") as exc:
        open_source(rtsp_server.url, **FAST)
    assert "\n" not in str(exc.value)


def test_http_mjpeg_live_stream_reconnects():
    with LoopbackHttp(mjpeg=True, fps=40, frames_per_connection=8) as server:
        with open_source(server.url("stream.mjpg"), **FAST) as src:
            assert isinstance(src, LiveSource)
            got = []
            for f in src:
                got.append((f.index, decode_index(f.image)))
                if len(got) >= 20:
                    break
    assert [i for i, _ in got] == list(range(20))
    values = [v for _, v in got]
    assert values == sorted(values) and len(set(values)) == 20  # the camera's frames in order, none repeated
    assert src.stats.reconnects >= 2


def test_http_video_file_is_read_like_a_file(tmp_path):
    write_mjpeg_avi(tmp_path / "clip.avi", 15, fps=5.0)
    with LoopbackHttp(folder=tmp_path) as server:
        with open_source(server.url("clip.avi")) as src:
            assert isinstance(src, VideoFileSource) and not src.live
            frames = list(src)
        with pytest.raises(SourceError, match="stream did not open"):
            open_source(server.url("missing.avi"), **FAST)
    assert [f.index for f in frames] == list(range(15))
    assert [f.time for f in frames] == pytest.approx([i / 5.0 for i in range(15)])


def test_refused_and_unknown_hosts_and_webcams():
    with pytest.raises(SourceError, match="connection refused by 127.0.0.1:9"):
        open_source("http://127.0.0.1:9/stream.mjpg", **FAST)
    with pytest.raises(SourceError, match="unknown host"):
        open_source("rtsp://no-such-host.invalid/cam", **FAST)
    with pytest.raises(SourceError, match="cannot open webcam 63"):
        open_source(63)
    with pytest.raises(SourceError, match="cannot open webcam 63"):
        open_source("63")


def test_credentials_never_leak():
    assert redact("rtsp://admin:secret@10.0.0.5:554/h264") == "rtsp://10.0.0.5:554/h264"
    assert redact("http://host/x") == "http://host/x"
    with pytest.raises(SourceError) as exc:
        open_source("rtsp://admin:secret@127.0.0.1:9/h264", **FAST)
    assert "secret" not in str(exc.value) and "admin" not in str(exc.value)


def test_rtsp_frames_delivered_during_a_stall_keep_their_capture_time(rtsp_server):
    """A frozen camera whose buffered frames trickle in (measured: frames captured before a 12 s freeze arrived 5 s
    and 10 s into it, stamped as current before occpos.sources.stream_clock): every frame's capture time is at
    most its arrival, frames arriving in the freeze are stamped from before it, and after the freeze the stamps
    are current again."""
    src = open_source(rtsp_server.url, **dict(FAST, read_timeout=5.0))
    got: list[tuple[float, float]] = []  # (arrival wall clock, capture_time)

    def run():
        for f in src:
            got.append((time.time(), f.capture_time))

    th = threading.Thread(target=run, daemon=True)
    th.start()
    try:
        deadline = time.monotonic() + 10
        while len(got) < 5 and time.monotonic() < deadline:
            time.sleep(0.05)
        rtsp_server.proc.send_signal(signal.SIGSTOP)
        t_stop = time.time()
        time.sleep(8.0)
        rtsp_server.proc.send_signal(signal.SIGCONT)
        t_cont = time.time()
        deadline = time.monotonic() + 15
        while not any(a > t_cont + 1.0 for a, _ in got) and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        src.close()
    assert len(got) >= 5
    assert all(c <= a + 1e-6 for a, c in got)
    stamps = [c for _, c in got]
    assert all(b > a for a, b in zip(stamps, stamps[1:], strict=False))
    during = [(a, c) for a, c in got if t_stop + 1.0 < a < t_cont]
    assert all(c < t_stop + 0.5 for _, c in during), during  # old data are never stamped as current
    after = [(a, c) for a, c in got if a > t_cont + 1.0]
    assert after and all(a - c < 1.0 for a, c in after[-3:])
    assert src.stats.late >= len(during)
