"""`occpos track` says which frame rate its times use and where it came from (issue 15, first run: PETS' AVI
header says 10 frames/s, the recording is 7)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from occpos.app.track_job import Inputs, TrackJob, frame_rate
from occpos.cli import main
from occpos.sources import open_source
from sources_media import write_mjpeg_avi
from testkit import REPO, look_at_camera


def _job(tmp_path: Path, **kw) -> TrackJob:
    return TrackJob(outdir=tmp_path / "out", camera=tmp_path / "cam.yaml", **kw)


def _rate_of_video(tmp_path: Path, fps: float | None):
    video = write_mjpeg_avi(tmp_path / "v.avi", 3, fps=10.0)
    src = open_source(str(video), fps=fps)
    try:
        cam = look_at_camera([0, 0, 3], [4, 0, 0], size=src.size)
        return frame_rate(_job(tmp_path, source=str(video), fps=fps), Inputs(camera=cam, source=src))
    finally:
        src.close()


def test_video_header_rate_and_its_origin(tmp_path):
    rate = _rate_of_video(tmp_path, None)
    assert rate.fps == pytest.approx(10.0) and rate.origin == "video header"
    assert "10 frames/s from the video header of v.avi" in rate.text


def test_fps_option_wins_and_names_the_header(tmp_path):
    rate = _rate_of_video(tmp_path, 7.0)
    assert rate.fps == 7.0 and rate.origin == "--fps"
    assert rate.text == "7 frames/s from --fps (the video header says 10)"


def _keypoints(path: Path, times: list[float]) -> Path:
    with path.open("w") as fh:
        for i, t in enumerate(times):
            fh.write(json.dumps({"format": "occpos-keypoints/1", "frame": i, "time": t, "width": 64, "height": 48,
                                 "people": []}) + "\n")
    return path


def test_keypoints_times_give_the_rate(tmp_path):
    kp = _keypoints(tmp_path / "kp.jsonl", [i / 7.0 for i in range(30)])
    rate = frame_rate(_job(tmp_path, keypoints=kp, fps=10.0), Inputs(camera=look_at_camera([0, 0, 3], [4, 0, 0])))
    assert rate.fps == pytest.approx(7.0) and rate.origin == "keypoints times"
    assert "(--fps 10 is not used for times)" in rate.text


def test_keypoints_without_times_say_so(tmp_path):
    kp = _keypoints(tmp_path / "kp.jsonl", [0.0] * 5)
    rate = frame_rate(_job(tmp_path, keypoints=kp), Inputs(camera=look_at_camera([0, 0, 3], [4, 0, 0])))
    assert rate.fps is None and rate.origin == "none" and "give --fps" in rate.text


def test_track_prints_the_rate_on_stderr(tmp_path, capsys):
    from occpos.simulate import run_scene, write_result

    sim = tmp_path / "sim"
    write_result(run_scene(str(REPO / "scenes" / "thesis_static.yaml")), sim)
    argv = ["track", "-k", str(sim / "irl.jsonl"), "-c", str(sim / "irl.yaml"), "--max-frames", "3", "--no-map"]
    rc = main([*argv, "-o", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert rc == 0, err
    lines = [ln for ln in err.splitlines() if ln.startswith("occpos: frame rate ")]
    assert lines == [f"occpos: frame rate 10 frames/s from the times in {sim / 'irl.jsonl'}"], err
    assert main([*argv, "-o", str(tmp_path / "quiet"), "-q"]) == 0
    assert "frame rate" not in capsys.readouterr().err       # --quiet: errors only


def test_corrupt_keypoints_give_no_rate_and_no_traceback(tmp_path):
    kp = tmp_path / "kp.jsonl"
    kp.write_bytes(b'{"frame": 0}\n[1, 2]\n{"frame": "x", "time": null}\n\xff\xfe\n{"frame": 5, "time": 1.0}\n')
    rate = frame_rate(_job(tmp_path, keypoints=kp), Inputs(camera=look_at_camera([0, 0, 3], [4, 0, 0])))
    assert rate.fps is None and rate.origin == "none"
    (tmp_path / "bad.jsonl").write_bytes(b"garbage")
    rate = frame_rate(_job(tmp_path, keypoints=tmp_path / "bad.jsonl"), Inputs(camera=look_at_camera([0, 0, 3],
                                                                                                      [4, 0, 0])))
    assert rate.fps is None


def test_fps_equal_to_the_keypoints_times_is_not_flagged(tmp_path):
    kp = _keypoints(tmp_path / "kp.jsonl", [i / 7.0 for i in range(30)])
    rate = frame_rate(_job(tmp_path, keypoints=kp, fps=7.0), Inputs(camera=look_at_camera([0, 0, 3], [4, 0, 0])))
    assert rate.text == f"7 frames/s from the times in {kp}"
