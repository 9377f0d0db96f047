"""The edge node's looping (``occpos publish --loop``): a file published again and again as one live stream."""

from __future__ import annotations

import json

from occpos.app.edge_node import looped
from occpos.cli import main


def _file(path, frames):
    path.write_text("".join(json.dumps({"frame": f, "time": t, "width": 1920, "height": 1080, "people": []}) + "\n"
                            for f, t in frames))
    return path


def test_looped_passes_continue_frames_and_times(tmp_path):
    kp = _file(tmp_path / "kp.jsonl", [(5, 10.0), (6, 10.1), (7, 10.2)])
    got = [(fk.frame, round(fk.time, 6)) for fk in looped(kp, 3)]
    assert got == [(5, 10.0), (6, 10.1), (7, 10.2), (8, 10.3), (9, 10.4), (10, 10.5), (11, 10.6), (12, 10.7),
                   (13, 10.8)]
    assert [fk.frame for fk in looped(kp, 1)] == [5, 6, 7]


def test_looped_endless_and_degenerate_files(tmp_path):
    kp = _file(tmp_path / "kp.jsonl", [(0, 0.0), (1, 0.5)])
    stream = looped(kp, 0)
    frames = [next(stream) for _ in range(1000)]
    assert [fk.frame for fk in frames] == list(range(1000))
    assert [fk.time for fk in frames[:5]] == [0.0, 0.5, 1.0, 1.5, 2.0] and frames[-1].time == 499.5
    assert list(looped(_file(tmp_path / "empty.jsonl", []), 0)) == []
    assert [fk.time for fk in looped(_file(tmp_path / "one.jsonl", [(3, 2.0)]), 3)] == [2.0, 3.0, 4.0]


def test_publish_cli_loop_and_duration(tmp_path, broker, thesis_camera, capsys):
    """--loop 3 publishes the file three times, every message delivered; --duration stops an endless loop."""
    cam = tmp_path / "cam.yaml"
    thesis_camera.save(cam)
    kp = _file(tmp_path / "kp.jsonl", [(k, k / 20) for k in range(10)])
    base = ["publish", "--camera", str(cam), "--keypoints", str(kp), "--broker", broker.url]
    assert main([*base, "--speed", "0", "--loop", "3"]) == 0
    assert "published 30 messages" in capsys.readouterr().out
    assert main([*base, "--loop", "0", "--duration", "1.2"]) == 0  # 20 frames/s for 1.2 s
    out = capsys.readouterr().out
    n = int(out.split("published ")[1].split()[0])
    assert 15 <= n <= 26 and f"{n} delivered, 0 undelivered" in out, out
    assert main([*base, "--loop", "-1"]) == 2


def test_node_started_after_start_at_skips_what_was_due(tmp_path, broker, thesis_camera):
    """A node ready only after --start-at publishes from the file's first frame, stamping every capture time
    that much behind the wall clock (out of step with the other cameras); with catch_up it joins in step."""
    import time

    from occpos.app.edge_node import run_node
    from occpos.camera.model import Camera
    from occpos.config import Config

    cam = tmp_path / "cam.yaml"
    thesis_camera.save(cam)
    kp = _file(tmp_path / "kp.jsonl", [(k, k / 20) for k in range(40)])  # 2 s at 20 Hz
    start = time.time() - 0.5
    r = run_node(Camera.load(cam), kp, broker.url, Config(), start_at=start, time_base=start, catch_up=True)
    assert 5 <= r["sent"] <= 30 and r["delivered"] == r["sent"], r  # the first 0.5 s (10 frames) were due
    r = run_node(Camera.load(cam), kp, broker.url, Config(), start_at=start, time_base=start)
    assert r["sent"] == 40  # without catch_up: every frame, late
