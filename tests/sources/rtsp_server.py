"""A real RTSP server for tests: GStreamer's gst-rtsp-server, run with Debian's ``/usr/bin/python3``.

Test side (project Python, stdlib only): :class:`RtspServer` starts/stops this file as a subprocess on a free
loopback port; :func:`rtsp_unavailable` says why it cannot run (None when it can). Tests under tests/sources get
the ``rtsp_server`` fixture from tests/sources/conftest.py; tests elsewhere can import the class with
``from sources.rtsp_server import RtspServer`` (tests/ is on sys.path through tests/conftest.py)::

    server = RtspServer(video="clip.avi").start()    # server.url == "rtsp://127.0.0.1:PORT/test"
    server.stop(); server.start()                   # same port: clients see a drop, then it is back

Server side:

The project's Python (pyenv) has no GObject bindings, so tests launch this file as a subprocess with the system
interpreter (packages python3-gi, gir1.2-gst-rtsp-server-1.0, gstreamer1.0-plugins-ugly for x264enc)::

    /usr/bin/python3 tests/sources/rtsp_server.py --port 8554 --path /test            # moving test pattern
    /usr/bin/python3 tests/sources/rtsp_server.py --port 8554 --video clip.avi        # any file decodebin reads

It serves H.264 (x264enc, zero-latency) over RTSP at ``rtsp://127.0.0.1:PORT/PATH`` and prints ``READY <url>``
on stdout once it listens. A test pattern is a live source (endless, real time); a file is played once in real
time per client session. Stop it with SIGTERM/SIGKILL. ``--check`` only verifies that the bindings and elements
exist (exit 0) or prints what is missing (exit 1).
"""

import argparse
import os
import select
import socket
import subprocess
import sys
import time
from pathlib import Path

SYSTEM_PYTHON = "/usr/bin/python3"  # Debian's interpreter, which has python3-gi
SCRIPT = Path(__file__).resolve()


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


_UNAVAILABLE: list = []


def rtsp_unavailable() -> str | None:
    """None when the GStreamer RTSP server can run here, else the reason (cached)."""
    if not _UNAVAILABLE:
        reason = None
        if not os.access(SYSTEM_PYTHON, os.X_OK):
            reason = f"{SYSTEM_PYTHON} not found (Debian python3 with python3-gi runs the RTSP server)"
        else:
            try:
                out = subprocess.run([SYSTEM_PYTHON, str(SCRIPT), "--check"], capture_output=True, text=True,
                                     timeout=30)
                if out.returncode != 0:
                    reason = (out.stdout.strip() or out.stderr.strip() or "check failed") + \
                        " (apt: python3-gi gir1.2-gst-rtsp-server-1.0 gstreamer1.0-plugins-ugly)"
            except (OSError, subprocess.TimeoutExpired) as exc:
                reason = f"cannot run {SYSTEM_PYTHON}: {exc}"
        _UNAVAILABLE.append(reason)
    return _UNAVAILABLE[0]


class RtspServer:
    """A gst-rtsp-server subprocess on 127.0.0.1: a moving test pattern (live, endless) or a video file.

    ``start()`` waits until it listens (raises RuntimeError with its log otherwise); ``stop()`` kills it;
    both can be repeated, on the same port. Use as a context manager to always stop it.
    """

    def __init__(self, port: int | None = None, path: str = "/test", video: str | Path | None = None,
                 width: int = 320, height: int = 240, fps: int = 15, log_path: str | Path | None = None) -> None:
        self.port = port or free_port()
        self.path = path
        self.url = f"rtsp://127.0.0.1:{self.port}{path}"
        self.args = ["--port", str(self.port), "--path", path, "--width", str(width), "--height", str(height),
                     "--fps", str(fps)] + (["--video", str(video)] if video else [])
        self.log_path = Path(log_path) if log_path else None
        self.proc: subprocess.Popen | None = None
        self.starts = 0

    def start(self, timeout: float = 15.0) -> "RtspServer":
        if self.proc is not None:
            return self
        err = open(self.log_path, "ab") if self.log_path else subprocess.DEVNULL  # noqa: SIM115
        deadline = time.monotonic() + timeout
        while True:
            self.proc = subprocess.Popen([SYSTEM_PYTHON, "-u", str(SCRIPT), *self.args], stdout=subprocess.PIPE,
                                         stderr=err, text=True)
            line = self._read_line(deadline)
            if line.startswith("READY"):
                break
            self.stop()
            if not line.startswith("FAILED") or time.monotonic() > deadline:  # FAILED: port still in TIME_WAIT
                raise RuntimeError(f"RTSP server did not start on port {self.port}: {line or 'no output'}")
            time.sleep(0.2)
        if err is not subprocess.DEVNULL:
            err.close()
        self.starts += 1
        return self

    def _read_line(self, deadline: float) -> str:
        assert self.proc is not None and self.proc.stdout is not None
        while time.monotonic() < deadline:
            ready, _, _ = select.select([self.proc.stdout], [], [], 0.1)
            if ready:
                return self.proc.stdout.readline().strip()
            if self.proc.poll() is not None:
                return f"exited with code {self.proc.returncode}"
        return "timed out"

    def stop(self) -> None:
        if self.proc is None:
            return
        self.proc.kill()
        self.proc.wait(10)
        if self.proc.stdout is not None:
            self.proc.stdout.close()
        self.proc = None

    def __enter__(self) -> "RtspServer":
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()




def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--host", default="127.0.0.1")
    ap.add_argument("--port", type=int, default=8554)
    ap.add_argument("--path", default="/test")
    ap.add_argument("--video", default="", help="video file to serve (decoded and re-encoded); default: pattern")
    ap.add_argument("--width", type=int, default=320, help="test pattern width, px")
    ap.add_argument("--height", type=int, default=240, help="test pattern height, px")
    ap.add_argument("--fps", type=int, default=15, help="test pattern frame rate, frames/s")
    ap.add_argument("--check", action="store_true", help="only check that GStreamer's RTSP server is usable")
    args = ap.parse_args()
    try:
        import gi

        gi.require_version("Gst", "1.0")
        gi.require_version("GstRtspServer", "1.0")
        from gi.repository import GLib, Gst, GstRtspServer
    except (ImportError, ValueError) as exc:
        print(f"MISSING GStreamer RTSP server bindings: {exc}", flush=True)
        return 1
    Gst.init(None)
    missing = [e for e in ("x264enc", "rtph264pay", "videotestsrc", "videoconvert", "decodebin")
               if Gst.ElementFactory.find(e) is None]
    if missing:
        print(f"MISSING GStreamer elements: {', '.join(missing)}", flush=True)
        return 1
    if args.check:
        print("OK", flush=True)
        return 0

    # key-int-max = one keyframe per second so a reconnecting client decodes within ~1 s.
    enc = (f"x264enc tune=zerolatency speed-preset=ultrafast key-int-max={args.fps} bitrate=800 "
           "! video/x-h264,profile=baseline ! rtph264pay name=pay0 pt=96 config-interval=1")
    if args.video:
        launch = f'( filesrc location="{args.video}" ! decodebin ! videoconvert ! video/x-raw,format=I420 ! {enc} )'
    else:
        launch = (f"( videotestsrc is-live=true pattern=ball ! video/x-raw,width={args.width},"
                  f"height={args.height},framerate={args.fps}/1 ! videoconvert ! video/x-raw,format=I420 ! {enc} )")
    server = GstRtspServer.RTSPServer()
    server.set_address(args.host)
    server.set_service(str(args.port))
    factory = GstRtspServer.RTSPMediaFactory()
    factory.set_launch(launch)
    factory.set_shared(not args.video)  # a live pattern is shared by all clients; a file restarts per client
    server.get_mount_points().add_factory(args.path, factory)
    if server.attach(None) == 0:
        print(f"FAILED to listen on {args.host}:{args.port}", flush=True)
        return 1
    print(f"READY rtsp://{args.host}:{args.port}{args.path}", flush=True)
    try:
        GLib.MainLoop().run()
    except KeyboardInterrupt:
        pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
