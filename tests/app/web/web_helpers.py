"""Helpers of the live-console tests: a simulated walk, a running ``occpos track --web`` job, and headless
Chromium driven over the Chrome DevTools protocol (the ``websockets`` package)."""

from __future__ import annotations

import base64
import contextlib
import importlib.util
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path
from typing import Any

import cv2
import numpy as np

REPO = Path(__file__).resolve().parents[3]
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


def _synth() -> Any:
    """tests/track/synth.py (walking bodies projected into keypoints), loaded by path."""
    spec = importlib.util.spec_from_file_location("track_synth", REPO / "tests" / "track" / "synth.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


# two people walking slowly in the middle of the thesis camera's view (they stay in view for > 30 s)
SLOW_WALKERS = [((3.0, 4.5), (0.10, 0.0), 1.70), ((6.0, 6.5), (0.0, -0.08), 1.85)]


def write_scene(tmp_path: Path, camera: Any, n_frames: int, fps: float = 10.0) -> tuple[Path, Path]:
    """(camera file, keypoints JSONL of :data:`SLOW_WALKERS` for ``n_frames`` at ``fps``)."""
    cam, kp = tmp_path / "cam.yaml", tmp_path / "kp.jsonl"
    camera.save(cam)
    _synth().write_walk(kp, camera, n_frames=n_frames, fps=fps, people=SLOW_WALKERS)
    return cam, kp


def small_camera() -> Any:
    """The thesis lab camera at a third of its resolution (640 x 360 px), so that a test video stays small."""
    from testkit import look_at_camera

    K = np.array([[1317.08, 0, 989.35], [0, 1324.36, 581.99], [0, 0, 3.0]]) / 3.0
    return look_at_camera(center=[1.0, 5.5, 4.0], target=[5.5, 5.5, 0.0], K=K, size=(640, 360), name="irl")


def write_video(path: Path, n_frames: int, size: tuple[int, int], fps: float = 10.0) -> Path:
    """An MJPG .avi of ``n_frames`` grey frames with the frame index written in (the SOURCE of a test job)."""
    w, h = size
    out = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, (w, h))
    for i in range(n_frames):
        img = np.full((h, w, 3), 70, np.uint8)
        cv2.putText(img, str(i), (10, 30), cv2.FONT_HERSHEY_SIMPLEX, 1.0, (255, 255, 255), 2)
        out.write(img)
    out.release()
    return path


def env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(REPO / "src") + os.pathsep + os.environ.get("PYTHONPATH", "")}


class Job:
    """``occpos COMMAND ... --web 127.0.0.1:0`` as a subprocess; ``url`` once the console listens."""

    def __init__(self, args: list[str], timeout: float = 30.0, command: str = "track") -> None:
        self.t_launch = time.time()  # wall clock (s) before the job starts: its first frame comes later
        self.proc = subprocess.Popen([sys.executable, "-m", "occpos.cli", command, *args], env=env(),
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                     start_new_session=True)
        self.lines: list[str] = []
        self._got = threading.Event()
        self.url: str | None = None
        threading.Thread(target=self._read, daemon=True).start()
        self._got.wait(timeout)

    def _read(self) -> None:
        assert self.proc.stderr is not None
        for line in self.proc.stderr:
            self.lines.append(line)
            if "web console at " in line and self.url is None:
                self.url = line.split("web console at ")[1].split()[0]
                self._got.set()
        self._got.set()

    def stop(self) -> int:
        """SIGINT (Ctrl-C) -> the exit code."""
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGINT)
        try:
            return self.proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, signal.SIGKILL)
            return self.proc.wait(timeout=10)


def get(url: str, timeout: float = 10.0) -> tuple[int, bytes, dict[str, str]]:
    """(status, body, headers) of a GET, HTTP errors included."""
    try:
        with urllib.request.urlopen(url, timeout=timeout) as r:
            return r.status, r.read(), {k.lower(): v for k, v in r.headers.items()}
    except urllib.error.HTTPError as e:
        return e.code, e.read(), {k.lower(): v for k, v in e.headers.items()}


def wait_state(url: str, people: int = 2, timeout: float = 30.0) -> dict:
    """The first ``/api/state`` with ``people`` people (the tracker confirms a track after a few frames)."""
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        code, body, headers = get(url + "api/state")
        if code == 200:
            assert headers["content-type"].startswith("application/json")
            st = json.loads(body)
            if len(st["people"]) == people:
                return st
        time.sleep(0.1)
    raise AssertionError(f"no state with {people} people within {timeout} s")


def post(url: str, body: Any, token: str | None = None) -> tuple[int, dict]:
    headers = {"Content-Type": "application/json"}
    if token is not None:
        headers["Authorization"] = "Bearer " + token
    req = urllib.request.Request(url, data=json.dumps(body).encode(), method="POST", headers=headers)
    try:
        with urllib.request.urlopen(req, timeout=10) as r:
            return r.status, json.loads(r.read())
    except urllib.error.HTTPError as e:
        return e.code, json.loads(e.read())


def first_jpeg(url: str) -> tuple[str, bytes]:
    """The content type and the first JPEG of an MJPEG stream (parts ended by the boundary)."""
    with urllib.request.urlopen(url, timeout=10) as r:
        ctype = r.headers["content-type"]
        boundary = b"--" + ctype.split("boundary=")[1].encode()
        data = b""
        while data.count(boundary) < 2:
            data += r.read1(65536)
        part = data.split(boundary)[1]
        head, body = part.split(b"\r\n\r\n", 1)
        assert b"Content-Type: image/jpeg" in head
        return ctype, body[:-2]  # the CRLF before the next boundary


class Browser:
    """Headless Chromium with a DevTools connection to its one page: ``call`` a CDP method, ``errors`` seen."""

    def __init__(self, profile: Path, size: tuple[int, int] = (1400, 1000)) -> None:
        from websockets.sync.client import connect

        assert CHROMIUM is not None
        profile.mkdir(parents=True, exist_ok=True)
        cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
               "--disable-background-networking", "--disable-component-update", "--disable-sync",
               "--force-device-scale-factor=1", "--remote-debugging-port=0", "--remote-allow-origins=*",
               f"--user-data-dir={profile}", f"--window-size={size[0]},{size[1]}", "about:blank"]
        self.proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                     start_new_session=True)
        port = self._port(profile / "DevToolsActivePort")
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=10) as r:
            page = next(t for t in json.loads(r.read()) if t["type"] == "page")
        self._stack = contextlib.ExitStack()
        self.ws = self._stack.enter_context(connect(page["webSocketDebuggerUrl"], max_size=None, open_timeout=10))
        self.next_id = 0
        self.events: list[dict] = []
        for m in ("Runtime.enable", "Log.enable", "Page.enable"):
            self.call(m)

    def _port(self, path: Path, timeout: float = 30.0) -> int:
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            if path.exists() and path.read_text().strip():
                return int(path.read_text().split()[0])
            time.sleep(0.05)
        raise AssertionError("chromium did not open its DevTools port")

    def call(self, method: str, **params: Any) -> dict:
        self.next_id += 1
        self.ws.send(json.dumps({"id": self.next_id, "method": method, "params": params}))
        while True:
            msg = json.loads(self.ws.recv(timeout=30))
            if msg.get("id") == self.next_id:
                assert "error" not in msg, msg
                return msg.get("result", {})
            self.events.append(msg)

    def js(self, expression: str) -> Any:
        res = self.call("Runtime.evaluate", expression=expression, returnByValue=True)
        assert "exceptionDetails" not in res, res
        return res["result"].get("value")

    def wait_js(self, expression: str, timeout: float = 30.0) -> Any:
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            v = self.js(expression)
            if v:
                return v
            time.sleep(0.1)
        raise AssertionError(f"timed out waiting for {expression}")

    def screenshot(self) -> np.ndarray:
        png = base64.b64decode(self.call("Page.captureScreenshot", format="png")["data"])
        return cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)

    def errors(self) -> list[str]:
        """Console errors, uncaught exceptions and error log entries (network failures included)."""
        out = []
        for e in self.events:
            m, p = e.get("method"), e.get("params", {})
            if m == "Runtime.exceptionThrown":
                out.append(json.dumps(p["exceptionDetails"])[:300])
            elif m == "Runtime.consoleAPICalled" and p.get("type") in ("error", "assert"):
                out.append(json.dumps(p.get("args"))[:300])
            elif m == "Log.entryAdded" and p["entry"].get("level") == "error":
                out.append(p["entry"].get("text", "")[:300])
        return out

    def close(self) -> None:
        try:
            self._stack.close()
        finally:
            if self.proc.poll() is None:
                os.killpg(self.proc.pid, signal.SIGTERM)
                try:
                    self.proc.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    os.killpg(self.proc.pid, signal.SIGKILL)
                    self.proc.wait(timeout=10)
