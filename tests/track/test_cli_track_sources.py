"""``occpos track`` on a real video with the real pose model, and ``--publish`` to a real Mosquitto broker."""

from __future__ import annotations

import json
import os
import shutil
import socket
import subprocess
import threading
import time
from pathlib import Path

import pytest
from synth import write_walk

from occpos.cli import main
from occpos.track.output import COLUMNS, read_positions

REPO = Path(__file__).resolve().parents[2]
MOSQUITTO = shutil.which("mosquitto") or "/usr/sbin/mosquitto"


def test_track_real_video_with_pose_model(tmp_path, shared_data):
    import cv2

    video = shared_data("pets2009-s2l1", "video", "vtest.avi")
    out = tmp_path / "out"
    rc = main(["track", str(video), "--camera", str(REPO / "calib" / "pets2009_view001.yaml"), "-o", str(out),
               "--max-frames", "4", "--video", "--map", "-q"])
    assert rc == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["frames"]["processed"] == 4 and s["input"]["source"]["size"] == [768, 576]
    assert s["timings_s"]["pose"] > 0 and s["input"]["pose_model_sha256"]
    assert int(cv2.VideoCapture(str(out / "annotated.avi")).get(cv2.CAP_PROP_FRAME_COUNT)) == 4
    # three people walk in the first frames of S2.L1; with birth_hits = 3 they appear from the third frame
    rows = read_positions(out / "positions.csv")
    assert rows and min(r["frame"] for r in rows) == 2 and len({r["track_id"] for r in rows}) >= 2
    assert (out / "map.png").exists()


def test_track_video_size_mismatch(tmp_path, shared_data, thesis_camera):
    video = shared_data("pets2009-s2l1", "video", "vtest.avi")
    cam = tmp_path / "cam.yaml"
    thesis_camera.save(cam)  # 1920x1080 calibration, 768x576 video
    assert main(["track", str(video), "-c", str(cam), "-o", str(tmp_path / "o"), "-q"]) == 3
    assert main(["track", str(tmp_path / "missing.avi"), "-c", str(cam), "-o", str(tmp_path / "o"), "-q"]) == 4


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def mosquitto(tmp_path):
    if not Path(MOSQUITTO).exists():
        pytest.skip("mosquitto not installed (Debian package 'mosquitto'; scripts/setup.sh installs it)")
    port = _free_port()
    conf = tmp_path / "mosquitto.conf"
    lines = [f"listener {port} 127.0.0.1", "allow_anonymous true", "persistence false"]
    if os.geteuid() == 0:
        lines.append("user root")  # as root mosquitto switches to user 'mosquitto', who cannot read tmp files
    conf.write_text("\n".join(lines) + "\n")
    proc = subprocess.Popen([MOSQUITTO, "-c", str(conf)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=0.2).close()
            break
        except OSError:
            time.sleep(0.05)
    yield port
    proc.terminate()
    proc.wait(5)


def test_publish_estimates_to_broker(tmp_path, thesis_camera, mosquitto):
    pytest.importorskip("occpos.fuse.mqtt")
    import paho.mqtt.client as mqtt

    cam = tmp_path / "cam.yaml"
    thesis_camera.save(cam)
    kp = tmp_path / "kp.jsonl"
    write_walk(kp, thesis_camera, n_frames=10)
    got: list[dict] = []
    ready = threading.Event()
    sub = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2, client_id="track-test-sub")
    sub.on_connect = lambda c, u, f, rc, p=None: (c.subscribe("occpos/test/#", qos=1), ready.set())
    sub.on_message = lambda c, u, m: got.append(json.loads(m.payload))
    sub.connect("127.0.0.1", mosquitto)
    sub.loop_start()
    try:
        assert ready.wait(5)
        time.sleep(0.2)
        rc = main(["track", "-c", str(cam), "-k", str(kp), "-o", str(tmp_path / "o"), "-q", "--no-map",
                   "--publish", f"mqtt://127.0.0.1:{mosquitto}/occpos/test/people"])
        assert rc == 0
        deadline = time.monotonic() + 5
        while len(got) < 10 and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        sub.loop_stop()
        sub.disconnect()
    assert len(got) == 10
    assert all(isinstance(m, dict) for m in got)
    assert tuple(read_positions(tmp_path / "o" / "positions.csv")[0])[:len(COLUMNS)] == COLUMNS


def test_track_rtsp_stream(tmp_path, shared_data):
    """The PETS video served by a real GStreamer RTSP server; live source, frames may be dropped."""
    from sources.rtsp_server import RtspServer, rtsp_unavailable

    video = shared_data("pets2009-s2l1", "video", "vtest.avi")
    reason = rtsp_unavailable()
    if reason:
        pytest.skip(f"GStreamer RTSP server unavailable: {reason}")
    server = RtspServer(video=video, log_path=tmp_path / "rtsp.log").start()
    try:
        out = tmp_path / "out"
        rc = main(["track", server.url, "--camera", str(REPO / "calib" / "pets2009_view001.yaml"), "-o", str(out),
                   "--max-frames", "3", "-q", "--no-map"])
    finally:
        server.stop()
    assert rc == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["frames"]["processed"] == 3 and s["input"]["source"]["spec"].startswith("rtsp://")
    assert s["frames"]["source_stats"] is not None
