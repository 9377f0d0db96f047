"""End to end: ``occpos track --keypoints ... --zones`` and ``occpos aggregate --zones`` on a simulated walk,
against ``occpos zones check`` on the same run's positions.csv (the same rule)."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from occpos.cli import main
from occpos.errors import InputError

REPO = Path(__file__).resolve().parents[2]
# S = 1.6 * (0.1 + 0.1) = 0.32 m, warning to 0.82 m; the walker of thesis_walk goes along x = 5 m from y = 1.5 m.
# max_age 1 s: the live watchdog (wall clock) must not see a stall of this loaded test machine as a lost camera
ZONES = """format: occpos-zones/1
approach_speed: 1.6
stop_time: 0.1
response_time: 0.1
intrusion: 0.0
confidence: 0.95
restart_delay: 0.5
max_age: 1.0
zones:
  - name: press
    polygon: [[4.6, 6.0], [5.4, 6.0], [5.4, 6.6], [4.6, 6.6]]
    warning_margin: 0.5
"""
# the live S is pinned to the zone file's response time (the replay has no latency to measure); the node replays
# at 8x real time with a live clock, stamping times up to ~9 s ahead of the wall clock. The latency budget is
# widened: on a loaded test machine a window is sometimes decided > 0.1 s (the zone file's response_time) after
# its capture, a real 'latency' fault the replay cannot have (tests/app/test_zone_live.py tests that cause).
PINNED = "zones:\n  measured_latency: false\n  latency_budget: 5.0\nfuse:\n  max_clock_skew: 10.0\n"


@pytest.fixture(scope="module")
def walk(tmp_path_factory):
    folder = tmp_path_factory.mktemp("walk")
    assert main(["simulate", str(REPO / "scenes" / "thesis_walk.yaml"), "-o", str(folder / "sim"),
                 "--frames", "100"]) == 0
    (folder / "zones.yaml").write_text(ZONES)
    (folder / "cfg.yaml").write_text(PINNED)
    return folder


def _states(path: Path) -> dict[int, str]:
    with open(path, newline="") as fh:
        return {int(r["frame"]): r["state"] for r in csv.DictReader(fh)}


def _times(path: Path) -> dict[int, float]:
    with open(path, newline="") as fh:
        return {int(r["frame"]): float(r["time"]) for r in csv.DictReader(fh)}


def _check_against_replay(out: Path, zones: Path, tmp: Path) -> dict[int, str]:
    """``zones check`` on out/positions.csv gives the live states on every frame with rows, except within
    restart_delay (0.5 s) of the first row and of the end of a gap without rows longer than max_age (1 s): the
    live run decided the empty frames there (clear, nobody tracked; its interlock run started on them), the
    replay cannot know them and reads such a gap as a fault (occpos.zones.replay)."""
    assert main(["zones", "check", str(out / "positions.csv"), "--zones", str(zones), "-o", str(tmp)]) == 0
    live, replay = _states(out / "zone_states.csv"), _states(tmp / "zone_states.csv")
    t = _times(tmp / "zone_states.csv")
    times = sorted(t.values())
    restarts = [times[0]] + [b for a, b in zip(times, times[1:], strict=False) if b - a > 1.0 + 1e-9]
    compared = {f: s for f, s in replay.items() if not any(0 <= t[f] - r < 0.5 - 1e-9 for r in restarts)}
    assert len(compared) > 40
    assert {f: live[f] for f in compared} == compared
    return compared


def test_track_keypoints_with_zones_matches_zones_check(walk, tmp_path, capsys):
    out = tmp_path / "t"
    assert main(["track", "--keypoints", str(walk / "sim" / "irl.jsonl"), "--camera", str(walk / "sim" / "irl.yaml"),
                 "--zones", str(walk / "zones.yaml"), "--config", str(walk / "cfg.yaml"), "-o", str(out),
                 "--no-map", "--quiet"]) == 0
    compared = _check_against_replay(out, walk / "zones.yaml", tmp_path / "check")
    assert {"clear", "warning", "protective"} <= set(compared.values())  # the walk crosses the zone
    events = [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]
    assert [e["state"] for e in events][-1] == "fault" and events[-1]["reason"].startswith("stopped")
    assert all(e["decision_time"] > 1.6e9 for e in events)  # wall clock
    assert len(_states(out / "zone_states.csv")) == 100  # every frame decided, also those without rows
    outputs = json.loads((out / "summary.json").read_text())["outputs"]
    assert outputs["events"] == str(out / "events.jsonl") and outputs["zone_states"] == str(out / "zone_states.csv")


def test_track_zone_errors(walk, tmp_path, capsys):
    kp, cam = str(walk / "sim" / "irl.jsonl"), str(walk / "sim" / "irl.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text(ZONES.replace("max_age: 1.0", "max_age: 500"))
    assert main(["track", "--keypoints", kp, "--camera", cam, "--zones", str(bad), "-o", str(tmp_path / "a")]) == 3
    assert "max_age" in capsys.readouterr().err
    assert not (tmp_path / "a").exists()  # refused before anything was opened
    zones = str(walk / "zones.yaml")
    for opt, value, word in (("--opcua", "http://x:1", "--opcua"), ("--modbus", "host:99999", "--modbus"),
                             ("--zone-broker", "ftp://x", "broker URL")):
        assert main(["track", "--keypoints", kp, "--camera", cam, "--zones", zones, opt, value,
                     "-o", str(tmp_path / "b")]) == 3
        assert word in capsys.readouterr().err
    assert main(["track", "--keypoints", kp, "--camera", cam, "--modbus", "127.0.0.1:5020", "-o",
                 str(tmp_path / "c")]) == 2


def test_track_modbus_port_in_use_is_exit_4(walk, tmp_path, capsys):
    import socket

    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen()
    try:
        rc = main(["track", "--keypoints", str(walk / "sim" / "irl.jsonl"), "--camera", str(walk / "sim" / "irl.yaml"),
                   "--zones", str(walk / "zones.yaml"), "--modbus", f"127.0.0.1:{s.getsockname()[1]}",
                   "-o", str(tmp_path / "m"), "--quiet"])
    finally:
        s.close()
    err = capsys.readouterr().err
    assert rc == 4 and "--modbus 127.0.0.1:" in err and "Traceback" not in err


def test_aggregate_with_zones(walk, broker, tmp_path):
    from test_zone_live_outputs import _sub

    from occpos.app.edge_node import run_node
    from occpos.camera.model import Camera
    from occpos.config import Config
    from occpos.estimate.body import BodyModel

    out = tmp_path / "agg"
    args = ["aggregate", "--broker", broker.url, "-o", str(out), "--fps", "10", "--duration", "5",
            "--cameras", "irl", "--camera", str(walk / "sim" / "irl.yaml"), "--zones", str(walk / "zones.yaml"),
            "--config", str(walk / "cfg.yaml"), "--quiet"]
    agg = subprocess.Popen([sys.executable, "-m", "occpos.cli", *args], stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 8
    while time.monotonic() < deadline and not (out / "fused.jsonl").exists():
        time.sleep(0.05)
    time.sleep(0.3)
    t0 = time.time() + 0.3
    run_node(Camera.load(walk / "sim" / "irl.yaml"), walk / "sim" / "irl.jsonl", broker.url, Config(),
             BodyModel.default(), speed=8.0, start_at=t0, time_base=t0)
    _, stderr = agg.communicate(timeout=30)
    assert agg.returncode == 0, stderr
    compared = _check_against_replay(out, walk / "zones.yaml", tmp_path / "check")
    assert {"clear", "protective"} <= set(compared.values())
    events = [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]
    assert any(e["reason"].startswith("stale: no data for more than max_age") for e in events)  # node ended
    lat = [e["latency"] for e in events if e["latency"] is not None]
    assert lat and all(0 <= v < 5 for v in lat)  # capture (the node's send time) to decision, wall clock
    msgs = dict(_sub(broker, "occpos/zones/+/state", 2))  # retained on the aggregator's broker
    assert msgs["occpos/zones/press/state"]["state"] == "fault"  # the run ended
    assert msgs["occpos/zones/_all/state"]["state"] == "fault"


def _events(out: Path) -> list[dict]:
    return [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]


def test_track_input_error_leaves_every_zone_in_fault(walk, tmp_path):
    lines = (walk / "sim" / "irl.jsonl").read_text().splitlines()
    lines[30] = '{"format": "occpos-keypoints/1", "frame": "x"'
    kp = tmp_path / "kp.jsonl"
    kp.write_text("\n".join(lines) + "\n")
    out = tmp_path / "t"
    assert main(["track", "--keypoints", str(kp), "--camera", str(walk / "sim" / "irl.yaml"), "--zones",
                 str(walk / "zones.yaml"), "-o", str(out), "--no-map", "--quiet"]) == 3
    last = _events(out)[-1]
    assert last["state"] == "fault" and last["reason"].startswith(f"input: {kp}")


class _FailingPose:
    """A pose model whose inference fails on the third frame."""

    sha256 = "0" * 64

    def __init__(self, exc: Exception) -> None:
        self.exc, self.calls = exc, 0

    def info(self) -> dict:
        return {"path": "failing.onnx"}

    def frame_keypoints(self, image, frame, time_s, source, roi):
        from occpos.pose.keypoints import FrameKeypoints

        self.calls += 1
        if self.calls == 3:
            raise self.exc
        return FrameKeypoints(frame=frame, time=time_s, width=64, height=48, people=[], source=source)


@pytest.mark.parametrize("exc, reason", [(RuntimeError("inference failed"), "backend: the job failed (RuntimeError: "
                                          "inference failed)"),
                                         (InputError("model.onnx: bad output"), "backend: model.onnx: bad output")])
def test_pose_backend_failure_turns_every_zone_to_fault(exc, reason, walk, tmp_path, monkeypatch):
    from occpos.app import track_job
    from occpos.camera.io import save_camera
    from sources_media import write_mjpeg_avi
    from testkit import look_at_camera

    video = write_mjpeg_avi(tmp_path / "v.avi", 6, size=(64, 48))
    cam = look_at_camera(center=[5.0, 0.0, 3.0], target=[5.0, 6.0, 0.0], size=(64, 48), name="c",
                         K=[[60.0, 0, 32.0], [0, 60.0, 24.0], [0, 0, 1]], dist=[0, 0, 0, 0, 0])
    save_camera(cam, tmp_path / "cam.yaml")
    monkeypatch.setattr(track_job, "_pose_model", lambda cfg: _FailingPose(exc))
    job = track_job.TrackJob(outdir=tmp_path / "out", camera=tmp_path / "cam.yaml", source=str(video),
                             zones=walk / "zones.yaml", map=False, progress=False)
    with pytest.raises(type(exc)):
        track_job.run_track(job)
    events = _events(tmp_path / "out")
    assert events[-1]["state"] == "fault" and events[-1]["reason"] == reason
    assert events[-1]["frame"] == 1  # the last frame decided


def test_track_zone_states_on_mqtt(walk, broker, tmp_path):
    """--zone-broker: the retained zone state and the liveness topic after the run (fault: the job ended), and
    the events on PREFIX/zones/events as they were written."""
    from test_zone_live_outputs import _sub

    cfg = tmp_path / "cfg.yaml"
    cfg.write_text(PINNED.replace("zones:\n", "zones:\n  topic_prefix: cell7\n"))
    got: list = []
    sub = threading.Thread(target=lambda: got.extend(_sub(broker, "cell7/zones/events", 4, timeout=20)))
    sub.start()
    time.sleep(0.5)
    assert main(["track", "--keypoints", str(walk / "sim" / "irl.jsonl"), "--camera", str(walk / "sim" / "irl.yaml"),
                 "--zones", str(walk / "zones.yaml"), "--zone-broker", broker.url, "--config", str(cfg),
                 "-o", str(tmp_path / "t"), "--no-map", "--quiet"]) == 0
    sub.join(25)
    written = _events(tmp_path / "t")
    assert [e for _, e in got] == written[:4]
    msgs = dict(_sub(broker, "cell7/zones/+/state", 2))
    assert msgs["cell7/zones/press/state"]["state"] == "fault"
    assert msgs["cell7/zones/press/state"]["reason"].startswith("stopped")
    assert msgs["cell7/zones/_all/state"]["state"] == "fault"
