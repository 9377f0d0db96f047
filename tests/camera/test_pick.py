"""Landmark picking page: the real page's JavaScript in headless Chromium posts clicks, the server writes CSV."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import threading
import urllib.error
import urllib.request
from pathlib import Path

import cv2
import numpy as np
import pytest

from occpos.camera.landmarks import read_points
from occpos.camera.pick import PickServer
from occpos.cli import main

REPO = Path(__file__).resolve().parents[2]
IRL = REPO / "landmarks" / "irl_lab.csv"
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


def _frame(tmp_path: Path, ext: str = ".jpg", size=(1920, 1080)) -> Path:
    p = tmp_path / f"frame{ext}"
    img = np.random.default_rng(0).integers(0, 255, (size[1], size[0], 3), dtype=np.uint8)
    cv2.imwrite(str(p), img)
    return p


def _chromium(url: str, profile: Path) -> subprocess.Popen:
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
           "--disable-background-networking", "--disable-component-update", "--disable-sync",
           f"--user-data-dir={profile}", "--window-size=800,600", url]
    return subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, signal.SIGTERM)  # the process group this test started (chromium + its helpers)
            proc.wait(timeout=10)
        except (ProcessLookupError, subprocess.TimeoutExpired):
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)


@pytest.mark.skipif(CHROMIUM is None, reason="chromium not installed (Debian package 'chromium'; scripts/setup.sh)")
@pytest.mark.parametrize("zoom", [None, "2.5"])
def test_headless_chromium_clicks_written(tmp_path, zoom):
    frame = _frame(tmp_path)
    out = tmp_path / "points.csv"
    server = PickServer(frame, IRL, out)
    server.start()
    # original pixels with fractions; the page shows the 1920 px frame fitted to an 800 px window (scale ~0.41)
    # or zoomed 2.5x, so the JS must undo its display scale; landmark 23 is skipped
    clicks = [(100.25, 200.75), (1919.0, 0.0), None, (960.5, 540.5), (0.0, 1079.0), (333.3, 444.4),
              (1500.0, 900.125), (12.5, 7.25)]
    spec = ";".join("skip" if c is None else f"{c[0]},{c[1]}" for c in clicks)
    url = server.url + "?auto=" + spec + (f"&zoom={zoom}" if zoom else "")
    proc = _chromium(url, tmp_path / "profile")
    try:
        written = server.wait(timeout=60)
    finally:
        _stop(proc)
    assert written == out, "the page did not post the clicks within 60 s"
    pts = read_points(out)
    expect_ids = [i for i, c in zip(["21", "22", "23", "31", "32", "33", "41", "44"], clicks, strict=True) if c]
    assert pts.ids == expect_ids
    expect = np.array([c for c in clicks if c])
    assert np.abs(pts.values - expect).max() < 0.01  # px: the display scale is undone exactly


def _post(url: str, obj) -> tuple[int, dict]:
    req = urllib.request.Request(url + "points", data=json.dumps(obj).encode(), method="POST",
                                 headers={"Content-Type": "application/json"})
    try:
        with urllib.request.urlopen(req, timeout=10) as r:
            return r.status, json.loads(r.read())
    except urllib.error.HTTPError as e:
        return e.code, json.loads(e.read())


def test_server_pages_and_validation(tmp_path):
    frame = _frame(tmp_path, ".tiff", size=(640, 480))
    out = tmp_path / "p.csv"
    server = PickServer(frame, IRL, out)
    server.start()
    try:
        assert server.url.startswith("http://127.0.0.1:")
        with urllib.request.urlopen(server.url, timeout=10) as r:
            assert b"handleClick" in r.read()
        with urllib.request.urlopen(server.url + "image", timeout=10) as r:
            assert r.headers["Content-Type"] == "image/png"   # TIFF converted for the browser
            assert cv2.imdecode(np.frombuffer(r.read(), np.uint8), 1).shape == (480, 640, 3)
        with urllib.request.urlopen(server.url + "meta", timeout=10) as r:
            meta = json.loads(r.read())
        assert meta["image_size"] == [640, 480] and [m["id"] for m in meta["landmarks"]][:2] == ["21", "22"]
        code, body = _post(server.url, {"points": [{"id": "99", "u": 1, "v": 2}]})
        assert code == 400 and "unknown landmark id" in body["error"]
        code, body = _post(server.url, {"points": [{"id": "21", "u": 700, "v": 2}]})
        assert code == 400 and "outside the 640x480" in body["error"]
        assert not out.exists() and not server.done.is_set()
        code, body = _post(server.url, {"points": [{"id": "21", "u": 10.5, "v": 20.25},
                                                   {"id": "44", "u": 600, "v": 400}]})
        assert code == 200 and body["n"] == 2
        assert server.wait(timeout=10) == out
    finally:
        server.close()
    assert read_points(out).ids == ["21", "44"]


def test_cli_pick_times_out_cleanly(tmp_path, capsys):
    frame = _frame(tmp_path, ".png", size=(64, 48))
    rc = main(["calibrate", "pick", "--image", str(frame), "--landmarks", str(IRL), "-o", str(tmp_path / "p.csv"),
               "--no-browser", "--timeout", "0.5"])
    captured = capsys.readouterr()
    assert rc == 3 and "http://127.0.0.1:" in captured.out and "no points saved" in captured.err
    assert not (tmp_path / "p.csv").exists()


def test_cli_pick_bad_image(tmp_path, capsys):
    bad = tmp_path / "x.jpg"
    bad.write_text("not an image")
    rc = main(["calibrate", "pick", "--image", str(bad), "--landmarks", str(IRL), "-o", str(tmp_path / "p.csv"),
               "--no-browser"])
    assert rc == 3 and "cannot read as an image" in capsys.readouterr().err


def test_cli_pick_end_to_end(tmp_path, monkeypatch):
    """The CLI command serves until a client posts; here the client is a plain HTTP POST from a thread."""
    frame = _frame(tmp_path, ".png", size=(64, 48))
    out = tmp_path / "p.csv"
    started = threading.Event()
    box: dict = {}
    orig_start = PickServer.start

    def spy_start(self):
        box["url"] = self.url
        orig_start(self)
        started.set()

    monkeypatch.setattr(PickServer, "start", spy_start)

    def client():
        if started.wait(30):
            box["code"] = _post(box["url"], {"points": [{"id": "22", "u": 5, "v": 6}]})[0]

    t = threading.Thread(target=client, daemon=True)
    t.start()
    rc = main(["calibrate", "pick", "--image", str(frame), "--landmarks", str(IRL), "-o", str(out),
               "--no-browser", "--timeout", "30"])
    t.join(timeout=10)
    assert rc == 0 and box.get("code") == 200 and read_points(out).ids == ["22"]


@pytest.mark.skipif(CHROMIUM is None, reason="chromium not installed (Debian package 'chromium'; scripts/setup.sh)")
def test_page_floor_map_marks_the_landmark_to_click(tmp_path):
    """The page's JavaScript draws a floor map of the landmarks (SVG): each at its metres on one scale (x right,
    y up), the one to click now marked 'cur' (issue 15). Chromium's DOM after the page ran is checked."""
    import re

    from occpos.camera.landmarks import read_landmarks

    frame = _frame(tmp_path, ".png", size=(320, 240))
    server = PickServer(frame, IRL, tmp_path / "p.csv")
    server.start()
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run", "--disable-sync",
           "--disable-background-networking", "--disable-component-update", f"--user-data-dir={tmp_path / 'prof'}",
           "--virtual-time-budget=10000", "--dump-dom", server.url]
    try:
        dom = subprocess.run(cmd, capture_output=True, text=True, timeout=90, start_new_session=True).stdout
    finally:
        server.close()
    circles = [dict(re.findall(r'([\w-]+)="([^"]*)"', c)) for c in re.findall(r"<circle [^>]*>", dom)]
    by_id = {c["data-id"]: c for c in circles}
    lm = read_landmarks(IRL)
    ids = [str(i) for i in lm.ids]
    assert len(circles) == len(ids) and set(by_id) == set(ids), dom[-2000:]
    assert [i for i in ids if by_id[i]["class"] == "cur"] == [ids[0]]
    assert all(by_id[i]["class"] == "todo" for i in ids[1:])
    uv = np.array([[float(by_id[i]["cx"]), float(by_id[i]["cy"])] for i in ids])
    xy = lm.values[:, :2]
    # one scale on both axes, x right and y up: uv = a + k (x, -y)
    A = np.c_[np.ones(len(xy)), xy[:, 0]]
    kx = np.linalg.lstsq(A, uv[:, 0], rcond=None)[0][1]
    ky = np.linalg.lstsq(np.c_[np.ones(len(xy)), xy[:, 1]], uv[:, 1], rcond=None)[0][1]
    assert kx > 0 and ky == pytest.approx(-kx, rel=1e-6)
    assert np.abs(uv[:, 0] - uv[:, 0].mean() - kx * (xy[:, 0] - xy[:, 0].mean())).max() < 1e-6
    assert ((uv >= 0) & (uv <= 220)).all()
