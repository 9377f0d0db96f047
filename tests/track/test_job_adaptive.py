"""``occpos track`` with the track-guided adaptive pose runner (pose.adaptive) on the real PETS video."""

from __future__ import annotations

import json
from pathlib import Path

from occpos.cli import main
from occpos.track.output import read_positions

REPO = Path(__file__).resolve().parents[2]


def _run(tmp_path, video, name, config_text):
    cfg = tmp_path / f"{name}.yaml"
    cfg.write_text(config_text)
    out = tmp_path / name
    rc = main(["track", str(video), "--camera", str(REPO / "calib" / "pets2009_view001.yaml"), "-o", str(out),
               "--fps", "7", "--max-frames", "12", "--config", str(cfg), "-q"])
    assert rc == 0
    return out


def test_adaptive_pose_keeps_the_people_of_the_full_pass(tmp_path, shared_data):
    video = shared_data("pets2009-s2l1", "video", "vtest.avi")
    full = _run(tmp_path, video, "full", "pose:\n  adaptive: 0\n")
    adaptive = _run(tmp_path, video, "adaptive", "pose:\n  adaptive: 4\n  thread_spinning: false\n")
    rows_full, rows_adapt = read_positions(full / "positions.csv"), read_positions(adaptive / "positions.csv")
    by_frame = lambda rows: {f: sum(1 for r in rows if r["frame"] == f) for f in {r["frame"] for r in rows}}  # noqa: E731
    # crops between full passes find the same people (frames with output, and tracks per frame, agree)
    assert by_frame(rows_adapt) == by_frame(rows_full)
    s = json.loads((adaptive / "summary.json").read_text())
    assert s["config"]["pose"]["adaptive"] == 4 and s["frames"]["processed"] == 12


def test_negative_adaptive_is_an_input_error(tmp_path, shared_data):
    video = shared_data("pets2009-s2l1", "video", "vtest.avi")
    cfg = tmp_path / "bad.yaml"
    cfg.write_text("pose:\n  adaptive: -1\n")
    assert main(["track", str(video), "--camera", str(REPO / "calib" / "pets2009_view001.yaml"), "-o",
                 str(tmp_path / "o"), "--max-frames", "2", "--config", str(cfg), "-q"]) == 3
