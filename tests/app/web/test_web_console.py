"""The live console of a real ``occpos track --keypoints F --realtime --web 127.0.0.1:0`` run: /api/state against
positions.jsonl, /metrics through prometheus-client's parser, assets only, writes refused without a token, and
headless Chromium drawing the people at the pixels of their floor positions."""

from __future__ import annotations

import json
import time

import cv2
import numpy as np
import pytest
from prometheus_client.parser import text_string_to_metric_families
from web_helpers import (
    CHROMIUM,
    Browser,
    Job,
    first_jpeg,
    get,
    post,
    small_camera,
    wait_state,
    write_scene,
    write_video,
)

N_FRAMES = 400  # 40 s at 10 frames/s: the job outlives the checks; the test stops it with Ctrl-C (SIGINT)


@pytest.fixture(scope="module")
def job(tmp_path_factory):
    """The job: keypoints of two walkers plus a video SOURCE of the same frames (for /video/irl)."""
    tmp = tmp_path_factory.mktemp("console")
    camera = small_camera()
    cam, kp = write_scene(tmp, camera, N_FRAMES)
    video = write_video(tmp / "frames.avi", N_FRAMES, camera.image_size)
    out = tmp / "out"
    j = Job([str(video), "-c", str(cam), "-k", str(kp), "-o", str(out), "--realtime", "--web", "127.0.0.1:0",
             "-q"])
    j.out = out
    j.tmp = tmp
    assert j.url is not None, "".join(j.lines)
    yield j
    rc = j.stop()
    summary = json.loads((out / "summary.json").read_text())
    assert rc == 130 and summary["interrupted"], (rc, "".join(j.lines))  # Ctrl-C: complete, readable outputs


def _rows_of_frame(out, frame: int) -> list[dict]:
    lines = (out / "positions.jsonl").read_text().splitlines()
    return [r for r in map(json.loads, lines) if r["frame"] == frame]


def _state(url: str) -> dict:
    return wait_state(url, people=2, timeout=20)


def test_state_matches_the_positions_of_its_frame(job):
    st = _state(job.url)
    assert list(st) == ["format", "time", "frame", "people", "zones", "health"]
    assert st["format"] == "occpos-state/1"
    rows = _rows_of_frame(job.out, st["frame"])  # written (and flushed) before the live sink saw the frame
    assert rows and len(st["people"]) == len(rows)
    by_id = {r["track_id"]: r for r in rows}
    for p in st["people"]:
        assert list(p) == ["track_id", "x", "y", "cov", "vx", "vy", "height", "predicted", "cameras"]
        r = by_id[p["track_id"]]
        assert (p["x"], p["y"], p["vx"], p["vy"], p["height"], p["predicted"]) == \
            (r["x"], r["y"], r["vx"], r["vy"], r["height"], r["predicted"])
        assert p["cov"] == [r["cov_xx"], r["cov_xy"], r["cov_yy"]]
        assert p["cameras"] == ([] if p["predicted"] else ["irl"])
    assert st["time"] == rows[0]["time"]
    cam = st["health"]["cameras"][0]
    assert list(cam) == ["name", "fps", "latency_p50", "latency_p99", "last_frame_age", "dropped", "reconnects",
                         "state"]
    assert cam["name"] == "irl" and cam["state"] == "ok" and cam["dropped"] == 0
    assert st["health"]["broker"] == "none" and st["zones"] == []


def test_realtime_paces_the_file(job):
    """--realtime: a frame is processed no earlier than its time after the first frame's (times start at 0 s
    here, and the first frame comes after the launch), and the job goes on at about the file's 10 frames/s."""
    a = _state(job.url)
    assert a["time"] <= time.time() - job.t_launch   # without pacing the 40 s file ends within ~1 s
    time.sleep(1.5)
    b = _state(job.url)
    assert b["time"] <= time.time() - job.t_launch
    assert b["frame"] - a["frame"] >= 5              # and it keeps going (10 frames/s, at least half of it)
    fps = b["health"]["cameras"][0]["fps"]
    assert fps is not None and 5.0 < fps < 15.0


def test_metrics_parse_with_prometheus_client(job):
    _state(job.url)
    code, body, headers = get(job.url + "metrics")
    assert code == 200 and headers["content-type"].startswith("text/plain")
    fams = {f.name: f for f in text_string_to_metric_families(body.decode())}
    for name in ("occpos_frames", "occpos_fps", "occpos_latency_seconds", "occpos_dropped_frames",
                 "occpos_reconnects", "occpos_people", "occpos_zone_state"):
        assert name in fams, name
    frames = next(s.value for s in fams["occpos_frames"].samples if s.name == "occpos_frames_total")
    assert frames >= 1
    people = fams["occpos_people"].samples[0].value
    assert people == 2
    assert fams["occpos_latency_seconds"].type == "histogram"
    assert {s.labels["camera"] for s in fams["occpos_fps"].samples} == {"irl"}


def test_video_streams_the_source_frames(job):
    _state(job.url)
    ctype, jpeg = first_jpeg(job.url + "video/irl")
    assert ctype.startswith("multipart/x-mixed-replace")
    assert cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR).shape == (360, 640, 3)


def test_only_assets_are_served_and_writes_need_a_token(job):
    assert get(job.url)[0] == 200 and b"console.js" in get(job.url)[1]
    assert get(job.url + "static/console.js")[0] == 200
    for bad in ("static/../../../../etc/passwd", "static/..%2f..%2fconfig.py", "static/%2e%2e/server.py",
                "static/__init__.py", "static/assets/console.js", "../etc/passwd", "src/occpos/config.py",
                "static/..%5c..%5cserver.py"):
        code, body, _ = get(job.url + bad)
        assert code == 404 and b"root:" not in body and b"import" not in body, bad
    assert get(job.url + "video/other")[0] == 404  # no such camera in this job
    code, body = post(job.url + "api/zones/active", {"zones": []})
    assert code == 403 and "read-only" in body["error"]
    code, body = post(job.url + "api/zones/press/reset", {}, token="x" * 32)
    assert code == 403


@pytest.mark.skipif(CHROMIUM is None, reason="chromium not installed (Debian package 'chromium')")
def test_chromium_draws_people_at_their_floor_pixels(job):
    _state(job.url)
    browser = Browser(job.tmp / "profile")
    try:
        browser.call("Page.navigate", url=job.url)
        browser.wait_js("window.occpos && window.occpos.updates >= 5 && window.occpos.drawn !== null"
                        " && document.querySelector('#videos img') !== null"
                        " && document.querySelector('#videos img').naturalWidth === 640")
        got = browser.js("""(() => { occpos.hold = true; const s = occpos.drawn;
            return {state: s, updates: occpos.updates,
                    px: s.people.map(p => [p.track_id, ...occpos.toPage(p.x, p.y), occpos.colour(p.track_id)]),
                    scroll: [window.scrollX, window.scrollY]}; })()""")
        img = browser.screenshot()
        cv2.imwrite(str(job.tmp / "console.png"), img)  # kept in the test's folder, for a look when it fails
        errors = browser.errors()
    finally:
        browser.close()
    assert not errors, errors
    assert got["updates"] >= 5 and got["scroll"] == [0, 0]
    state = got["state"]
    rows = _rows_of_frame(job.out, state["frame"])   # what the browser drew is what was written for that frame
    assert {(r["track_id"], r["x"], r["y"]) for r in rows} == {(p["track_id"], p["x"], p["y"])
                                                               for p in state["people"]}
    assert len(got["px"]) == 2
    for tid, u, v, colour in got["px"]:
        want = np.array([int(colour[5:7], 16), int(colour[3:5], 16), int(colour[1:3], 16)])  # BGR
        patch = img[int(round(v)) - 2:int(round(v)) + 3, int(round(u)) - 2:int(round(u)) + 3].reshape(-1, 3)
        assert np.abs(patch.astype(int) - want).max() <= 12, (tid, u, v, colour, patch[:3])
    # the transform is the floor's: x to the right, y up, the same scale on both axes
    (_, u1, v1, _), (_, u2, v2, _) = got["px"]
    p1, p2 = state["people"]
    sx, sy = (u2 - u1) / (p2["x"] - p1["x"]), -(v2 - v1) / (p2["y"] - p1["y"])
    assert sx > 0 and sy > 0 and abs(sx - sy) / sx < 0.02
