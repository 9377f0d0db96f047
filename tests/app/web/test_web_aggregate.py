"""``occpos aggregate --web``: the console of a real aggregator (Mosquitto, an edge node publishing a keypoints
file in real time) shows the fused rows of the window it serves."""

from __future__ import annotations

import json
import subprocess
import sys

from prometheus_client.parser import text_string_to_metric_families
from web_helpers import Job, env, get, wait_state, write_scene


def test_aggregate_serves_the_fused_state(tmp_path, broker, thesis_camera):
    cam, kp = write_scene(tmp_path, thesis_camera, 150)   # 15 s at 10 frames/s: stopped once the state is read
    out = tmp_path / "out"
    # the node starts alongside the aggregator (what it publishes before the aggregator subscribes is lost:
    # the file is long enough); --cameras irl: no wait for cameras to announce themselves
    node = subprocess.Popen([sys.executable, "-m", "occpos.cli", "publish", "--camera", str(cam),
                             "--keypoints", str(kp), "--broker", broker.url], env=env(),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    job = Job(["--broker", broker.url, "-o", str(out), "--camera", str(cam), "--fps", "10", "--duration", "30",
               "--cameras", "irl", "--web", "127.0.0.1:0", "-q"], command="aggregate")
    try:
        assert job.url is not None, "".join(job.lines)
        st = wait_state(job.url)
        metrics = get(job.url + "metrics")[1].decode()
    finally:
        node.terminate()   # the node's own end is tested elsewhere (tests/app/test_fuse_job.py)
        node.wait(timeout=10)
        job.stop()
    rows = [r for r in map(json.loads, (out / "positions.jsonl").read_text().splitlines())
            if r["frame"] == st["frame"]]
    assert {(r["track_id"], r["x"], r["y"]) for r in rows} == {(p["track_id"], p["x"], p["y"]) for p in st["people"]}
    assert all(p["cameras"] == ["irl"] for p in st["people"] if not p["predicted"])
    health = st["health"]
    assert [c["name"] for c in health["cameras"]] == ["irl"] and health["cameras"][0]["state"] == "ok"
    assert health["broker"] == broker.url
    fams = {f.name for f in text_string_to_metric_families(metrics)}
    assert {"occpos_frames", "occpos_people", "occpos_fps"} <= fams
