"""``occpos track --zones Z.yaml --web``: the console shows the real zone consumer's states (issue 14's
occpos.app.zone_live; skipped where it is not installed yet), equal to zone_states.csv of the same frame."""

from __future__ import annotations

import csv
import json

import pytest
from web_helpers import Job, get, small_camera, wait_state, write_scene

pytest.importorskip("occpos.app.zone_live", reason="the zone live consumer (issue 14) is not in this tree")

# S = 2.0 m/s * (0.25 + 0.5) s = 1.5 m; walker 2 passes ~1 m from the zone (protective), walker 1 far from it
ZONES = """format: occpos-zones/1
approach_speed: 2.0
stop_time: 0.5
response_time: 0.25
intrusion: 0.0
confidence: 0.95
restart_delay: 0.0
max_age: 1.0
zones:
  - name: cell
    polygon: [[7.0, 5.0], [8.0, 5.0], [8.0, 6.0], [7.0, 6.0]]
    warning_margin: 0.5
"""


def test_console_shows_the_zone_states_of_the_frame(tmp_path):
    cam, kp = write_scene(tmp_path, small_camera(), 300)
    zones = tmp_path / "zones.yaml"
    zones.write_text(ZONES)
    cfg = tmp_path / "cfg.yaml"
    cfg.write_text("zones:\n  measured_latency: false\n")   # S from the zone file: the same rule as a replay
    out = tmp_path / "out"
    job = Job(["-c", str(cam), "-k", str(kp), "-o", str(out), "--zones", str(zones), "--config", str(cfg),
               "--realtime", "--web", "127.0.0.1:0", "-q"])
    try:
        assert job.url is not None, "".join(job.lines)
        st = wait_state(job.url)
        scene = json.loads(get(job.url + "api/scene")[1])
    finally:
        job.stop()
    assert [z["name"] for z in scene["zones"]] == ["cell"] and scene["separation"] == pytest.approx(1.5)
    with open(out / "zone_states.csv", newline="") as fh:
        rows = {int(r["frame"]): r for r in csv.DictReader(fh) if r["zone"] == "cell"}
    (z,) = st["zones"]
    # the zone consumer runs before the console on every frame; a read between its update and the console's
    # may see the next frame's zone state with this frame's people
    match = [rows[f] for f in (st["frame"], st["frame"] + 1) if f in rows]
    assert any(r["state"] == z["state"] and float(r["min_margin"]) == pytest.approx(z["min_margin"], abs=1e-4)
               for r in match), (z, match)
