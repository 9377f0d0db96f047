"""Fixtures of the frame-source tests: a real RTSP server (GStreamer) and small generated videos."""

from __future__ import annotations

import pytest
from rtsp_server import RtspServer, rtsp_unavailable

from testkit import REPO, SHARED_DATA, look_at_camera, shared_path  # noqa: F401 (re-exported)


@pytest.fixture
def rtsp_server(tmp_path):
    """A started :class:`RtspServer` streaming a live 320x240 15 fps test pattern on a free loopback port.

    Skips (with the reason) where GStreamer's RTSP server bindings are missing; stopped after the test.
    ``rtsp_server.stop()`` / ``rtsp_server.start()`` restart it on the same port.
    """
    reason = rtsp_unavailable()
    if reason:
        pytest.skip(f"GStreamer RTSP server unavailable: {reason}")
    server = RtspServer(log_path=tmp_path / "rtsp_server.log")
    try:
        yield server.start()
    finally:
        server.stop()


@pytest.fixture
def rtsp_video_server(tmp_path):
    """Factory: ``rtsp_video_server(path_to_video)`` -> started RtspServer playing that file (once per client)."""
    reason = rtsp_unavailable()
    if reason:
        pytest.skip(f"GStreamer RTSP server unavailable: {reason}")
    servers: list[RtspServer] = []

    def make(video, **kw) -> RtspServer:
        server = RtspServer(video=video, log_path=tmp_path / f"rtsp_server{len(servers)}.log", **kw)
        servers.append(server)
        return server.start()

    try:
        yield make
    finally:
        for s in servers:
            s.stop()
