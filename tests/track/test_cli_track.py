"""``occpos track --keypoints`` end to end on synthetic walkers, interruption, and bad inputs."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from synth import write_walk

from occpos.cli import main
from occpos.track.output import COLUMNS, read_positions


@pytest.fixture
def scene(tmp_path, thesis_camera):
    cam_path = tmp_path / "cam.yaml"
    thesis_camera.save(cam_path)
    kp = tmp_path / "kp.jsonl"
    truth = write_walk(kp, thesis_camera, n_frames=40)
    return cam_path, kp, truth


def test_end_to_end_positions_summary_map(tmp_path, scene):
    cam, kp, truth = scene
    out = tmp_path / "out"
    rc = main(["track", "--camera", str(cam), "--keypoints", str(kp), "-o", str(out), "--smooth", "--map", "-q"])
    assert rc == 0
    with open(out / "positions.csv") as fh:
        header = next(csv.reader(fh))
    assert tuple(header[:len(COLUMNS)]) == COLUMNS
    rows = read_positions(out / "positions.csv")
    assert {r["track_id"] for r in rows} == {1, 2}
    tr = {(f, i): (x, y) for f, i, x, y in truth}
    # each track follows one walker: mean error after the height is known
    for tid in (1, 2):
        mine = [r for r in rows if r["track_id"] == tid and r["frame"] >= 20]
        pid = min((1, 2), key=lambda p: np.hypot(mine[0]["x"] - tr[(mine[0]["frame"], p)][0],
                                                 mine[0]["y"] - tr[(mine[0]["frame"], p)][1]))
        err = [np.hypot(r["x"] - tr[(r["frame"], pid)][0], r["y"] - tr[(r["frame"], pid)][1]) for r in mine]
        assert np.mean(err) < 0.10, (tid, np.mean(err))
    jl = [json.loads(s) for s in (out / "positions.jsonl").read_text().splitlines()]
    assert len(jl) == len(rows)
    s = json.loads((out / "summary.json").read_text())
    assert s["interrupted"] is False and s["frames"]["processed"] == 40
    heights = sorted(t["height"] for t in s["tracks"])
    assert heights == pytest.approx([1.70, 1.85], abs=0.04)
    assert "track" in s["timings_s"] and s["config"]["track"]["smooth"] is True
    assert (out / "map.png").stat().st_size > 1000
    assert len(read_positions(out / "positions_smoothed.csv")) == len(rows)


def test_video_written_from_keypoints_only(tmp_path, scene):
    import cv2

    cam, kp, _ = scene
    out = tmp_path / "v"
    assert main(["track", "-c", str(cam), "-k", str(kp), "-o", str(out), "--video", "--no-map",
                 "--max-frames", "5", "-q"]) == 0
    cap = cv2.VideoCapture(str(out / "annotated.avi"))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 5
    assert not (out / "map.png").exists()


def _long_walk(tmp_path, camera, n_frames, speed):
    """(camera file, keypoints JSONL of two people walking for ``n_frames`` at ``speed`` m/s, output folder)."""
    cam = tmp_path / "cam.yaml"
    camera.save(cam)
    kp = tmp_path / "long.jsonl"
    write_walk(kp, camera, n_frames=n_frames, people=[((2.0, 3.0), (speed, 0.0), 1.75),
                                                        ((4.0, 7.0), (0.0, -2 * speed / 3), 1.80)])
    return cam, kp, tmp_path / "out"


def test_sigterm_mid_run_leaves_complete_files(tmp_path, thesis_camera):
    cam, kp, out = _long_walk(tmp_path, thesis_camera, 600, 0.3)
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-c", "from occpos.cli import main; main()", "track", "-c", str(cam),
                             "-k", str(kp), "-o", str(out), "-q"], env=env, stderr=subprocess.PIPE)
    csv_path = out / "positions.csv"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        if csv_path.exists() and csv_path.read_text().count("\n") > 20:
            break
        time.sleep(0.05)
    # read while the run is in progress: every line complete
    partial = csv_path.read_text()
    assert partial.endswith("\n")
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err.decode()
    text = csv_path.read_text()
    assert text.endswith("\n")
    lines = text.splitlines()
    assert all(len(line.split(",")) == len(COLUMNS) for line in lines)
    assert 20 < len(lines) < 2 * 600
    for s in (out / "positions.jsonl").read_text().splitlines():
        json.loads(s)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] is True and 0 < summary["frames"]["processed"] < 600


def test_bad_inputs_and_exit_codes(tmp_path, scene, capsys):
    cam, kp, _ = scene
    out = tmp_path / "o"
    assert main(["track", "-c", str(tmp_path / "nope.yaml"), "-k", str(kp), "-o", str(out)]) == 3
    assert "nope.yaml" in capsys.readouterr().err
    assert main(["track", "-c", str(cam), "-o", str(out)]) == 2  # neither SOURCE nor --keypoints: usage
    assert main(["track", "-c", str(cam), "-k", str(kp), "-o", str(out), "--method", "magic"]) == 2
    assert main(["track", "-k", str(kp), "-o", str(out)]) == 2  # --camera missing: usage
    capsys.readouterr()

    # frames of another size than the calibration: refused, accepted with --rescale (same aspect ratio)
    small = tmp_path / "small.jsonl"
    with open(kp) as src, open(small, "w") as dst:
        for line in src:
            obj = json.loads(line)
            obj["width"], obj["height"] = 960, 540
            for p in obj["people"]:
                p["keypoints"] = [[u / 2, v / 2, c] for u, v, c in p["keypoints"]]
                p["bbox"] = [b / 2 for b in p["bbox"]]
            dst.write(json.dumps(obj) + "\n")
    assert main(["track", "-c", str(cam), "-k", str(small), "-o", str(out), "-q"]) == 3
    msg = capsys.readouterr().err
    assert "1920x1080" in msg and "960x540" in msg and "--rescale" in msg
    # the failed run left its own (empty) results: replacing them takes --overwrite
    assert main(["track", "-c", str(cam), "-k", str(small), "-o", str(out), "-q", "--rescale"]) == 3
    assert "--overwrite" in capsys.readouterr().err
    assert main(["track", "-c", str(cam), "-k", str(small), "-o", str(out), "-q", "--rescale", "--overwrite"]) == 0
    assert {r["track_id"] for r in read_positions(out / "positions.csv")} == {1, 2}

    # a malformed line: named with its line number; the rows before it and summary.json are complete
    bad = tmp_path / "bad.jsonl"
    lines = kp.read_text().splitlines()
    lines[9] = lines[9][:-20]
    bad.write_text("\n".join(lines) + "\n")
    out2 = tmp_path / "o2"
    assert main(["track", "-c", str(cam), "-k", str(bad), "-o", str(out2), "-q"]) == 3
    assert "bad.jsonl:10" in capsys.readouterr().err
    s = json.loads((out2 / "summary.json").read_text())
    assert "bad.jsonl:10" in s["error"] and s["frames"]["processed"] == 9
    assert max(r["frame"] for r in read_positions(out2 / "positions.csv")) == 8


@pytest.mark.parametrize("fmt", ["openpose", "coco"])
def test_keypoints_from_other_pose_estimators(tmp_path, scene, fmt):
    """--keypoints also reads an OpenPose JSON folder (BODY_25) and a COCO results JSON: same tracks as the JSONL."""
    from occpos.pose.formats import write_coco_results, write_openpose_folder
    from occpos.pose.keypoints import read_keypoints

    cam, kp, _ = scene
    frames = read_keypoints(kp)
    fps = 1.0 / (frames[1].time - frames[0].time)
    if fmt == "openpose":
        other = tmp_path / "openpose"
        write_openpose_folder(other, frames)      # no sizes, no times in OpenPose files
    else:
        other = tmp_path / "results.json"
        write_coco_results(other, frames)
    ref, out = tmp_path / "ref", tmp_path / "out"
    assert main(["track", "--camera", str(cam), "--keypoints", str(kp), "-o", str(ref), "-q"]) == 0
    assert main(["track", "--camera", str(cam), "--keypoints", str(other), "-o", str(out), "--fps", str(fps),
                 "-q"]) == 0
    a, b = read_positions(ref / "positions.csv"), read_positions(out / "positions.csv")
    assert len(a) == len(b) > 0
    assert [(r["frame"], r["track_id"]) for r in a] == [(r["frame"], r["track_id"]) for r in b]
    assert np.allclose([r["time"] for r in a], [r["time"] for r in b], atol=1e-6)
    assert np.allclose([(r["x"], r["y"]) for r in a], [(r["x"], r["y"]) for r in b], atol=2e-3)  # 3-decimal px


def test_a_rerun_never_truncates_an_earlier_runs_results(tmp_path, scene, capsys):
    """Issue 17 item 10: results in OUTDIR are kept unless --overwrite; every input is checked before that."""
    cam, kp, _ = scene
    out = tmp_path / "out"
    assert main(["track", "-c", str(cam), "-k", str(kp), "-o", str(out), "-q", "--no-map"]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert main(["track", "-c", str(cam), "-k", str(kp), "-o", str(out), "-q"]) == 3
    assert "pass --overwrite" in capsys.readouterr().err
    assert main(["track", "-c", str(tmp_path / "nope.yaml"), "-k", str(kp), "-o", str(out), "--overwrite"]) == 3
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # both failed runs: nothing touched
    assert main(["track", "-c", str(cam), "-k", str(kp), "-o", str(out), "-q", "--no-map", "--max-frames", "5",
                 "--overwrite"]) == 0
    assert json.loads((out / "summary.json").read_text())["frames"]["processed"] == 5


def test_a_camera_that_sees_no_floor_is_warned_about(tmp_path, scene, capsys):
    """Issue 17 item 12: a camera file in another convention (here: looking up) gives 0 estimates and a warning
    that names the likely causes, in stderr and summary.json."""
    cam, kp, _ = scene
    up = tmp_path / "up.yaml"
    up.write_text("name: irl\nimage_size: [1920, 1080]\nK: [[1317.08, 0, 989.35], [0, 1324.36, 581.99], [0, 0, 1]]\n"
                  "rvec: [0, 0, 0]\ntvec: [-5, -5, -4]\n")  # 4 m above the floor at (5, 5), looking straight up
    assert main(["track", "-c", str(up), "-k", str(kp), "-o", str(tmp_path / "o"), "-q", "--no-map"]) == 0
    err = capsys.readouterr().err
    assert err.count("occpos: warning:") == 1 and "miss the floor in front of camera irl" in err
    assert "mirrored (left-handed) world" in err and "z pointing down" in err and "floor not at z = 0" in err
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert s["rows"] == 0 and len(s["warnings"]) == 1 and "miss the floor" in s["warnings"][0]
    assert main(["track", "-c", str(cam), "-k", str(kp), "-o", str(tmp_path / "ok"), "-q", "--no-map"]) == 0
    assert "warning" not in capsys.readouterr().err
    assert json.loads((tmp_path / "ok" / "summary.json").read_text())["warnings"] == []


@pytest.mark.parametrize("opt", [["--fps", "0"], ["--fps", "nan"], ["--fps", "-7"], ["--max-frames", "0"]])
def test_bad_option_numbers_are_usage_errors(tmp_path, scene, capsys, opt):
    cam, kp, _ = scene
    assert main(["track", "-c", str(cam), "-k", str(kp), "-o", str(tmp_path / "o"), *opt]) == 2
    assert opt[0] in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_sigint_works_when_started_with_sigint_ignored(tmp_path, thesis_camera):
    """Issue 17 item 11: a background job of a script inherits SIGINT = ignored; occpos installs its handler,
    prints one line saying what it wrote, exits 130, and summary.json's last frame matches the rows."""
    cam, kp, out = _long_walk(tmp_path, thesis_camera, 3000, 0.05)
    proc = subprocess.Popen([sys.executable, "-c", "from occpos.cli import main; main()", "track", "-c", str(cam),
                             "-k", str(kp), "-o", str(out), "-q", "--video"], stderr=subprocess.PIPE,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    csv_path = out / "positions.csv"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not (csv_path.exists() and csv_path.read_text().count("\n") > 20):
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err.decode()
    lines = err.decode().strip().splitlines()
    # after the signal exactly one line (start-up warnings, e.g. the expected-sigma one, come before it)
    assert [i for i, line in enumerate(lines) if line.startswith("occpos: interrupted: ")] == [len(lines) - 1]
    assert "positions.csv" in lines[-1] and not any(line.startswith("Traceback") for line in lines)
    s = json.loads((out / "summary.json").read_text())
    last_row = max(r["frame"] for r in read_positions(csv_path))
    assert s["interrupted"] is True and s["frames"]["last"] == last_row  # both walkers are seen every frame
    assert f"{s['frames']['processed']} frames" in lines[0]
