"""The RTSP test-server helper itself: free ports, and a clear skip reason where GStreamer is missing."""

from __future__ import annotations

import socket

import rtsp_server


def test_free_port_is_bindable():
    port = rtsp_server.free_port()
    with socket.socket() as s:
        s.bind(("127.0.0.1", port))


def test_missing_system_python_gives_a_reason(monkeypatch):
    monkeypatch.setattr(rtsp_server, "SYSTEM_PYTHON", "/nonexistent/python3")
    monkeypatch.setattr(rtsp_server, "_UNAVAILABLE", [])
    reason = rtsp_server.rtsp_unavailable()
    assert reason and "/nonexistent/python3 not found" in reason


def test_failed_check_gives_a_reason(monkeypatch, tmp_path):
    fake = tmp_path / "python3"
    fake.write_text("#!/bin/sh\necho 'MISSING GStreamer RTSP server bindings: no gi'\nexit 1\n")
    fake.chmod(0o755)
    monkeypatch.setattr(rtsp_server, "SYSTEM_PYTHON", str(fake))
    monkeypatch.setattr(rtsp_server, "_UNAVAILABLE", [])
    reason = rtsp_server.rtsp_unavailable()
    assert reason.startswith("MISSING GStreamer RTSP server bindings") and "gir1.2-gst-rtsp-server-1.0" in reason
