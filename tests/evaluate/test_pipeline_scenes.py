"""The shipped scenes through simulate -> track (or fuse) -> evaluate, on short versions (real CLI, in-process).

Bounds are loose on purpose: they catch a broken stage (wrong units, swapped axes, lost people), not tune it.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from occpos.cli import main

REPO = Path(__file__).resolve().parents[2]


def simulate(name: str, out: Path, frames: int) -> Path:
    assert main(["simulate", str(REPO / "scenes" / f"{name}.yaml"), "-o", str(out), "--frames", str(frames)]) == 0
    return out


def track(sim: Path, cam: str, out: Path) -> Path:
    assert main(["track", "-c", str(sim / f"{cam}.yaml"), "-k", str(sim / f"{cam}.jsonl"), "-o", str(out),
                 "--no-video", "--no-map", "-q"]) == 0
    return out / "positions.csv"


def last_line(capsys) -> str:
    return capsys.readouterr().out.strip().splitlines()[-1]


@pytest.mark.parametrize("name, bound", [("thesis_static", 0.15), ("thesis_occluded", 0.35)])
def test_landmark_scenes(name, bound, tmp_path, capsys):
    sim = simulate(name, tmp_path / "sim", 120)          # visits of landmarks 21 and 31
    pos = track(sim, "irl", tmp_path / "trk")
    assert main(["evaluate", str(pos), "--landmarks", str(sim / "landmarks.csv"), "--visits",
                 str(sim / "visits.csv"), "-o", str(tmp_path / "rep")]) == 0
    assert last_line(capsys).startswith("summary: visits=2 missing=0")
    res = json.loads((tmp_path / "rep" / "landmarks.json").read_text())
    assert res["summary"]["max_error"] < bound


@pytest.mark.parametrize("name, frames", [("thesis_walk", 100), ("crossing", 120)])
def test_trajectory_scenes(name, frames, tmp_path, capsys):
    sim = simulate(name, tmp_path / "sim", frames)
    pos = track(sim, "irl", tmp_path / "trk")
    assert main(["evaluate", str(pos), "--truth", str(sim / "truth.csv"), "-o", str(tmp_path / "rep")]) == 0
    assert last_line(capsys).startswith("summary: MODA=")
    res = json.loads((tmp_path / "rep" / "trajectory.json").read_text())
    assert res["recall"] > 0.8 and res["mean_error"] < 0.15


def test_wildtrack_multicam_fused(tmp_path, capsys):
    sim = simulate("wildtrack_multicam", tmp_path / "sim", 40)
    cams = sorted(p.stem for p in sim.glob("*.jsonl"))
    args = ["fuse", "-o", str(tmp_path / "fuse"), "-q"]
    for c in cams:
        args += ["--camera", str(sim / f"{c}.yaml"), "--keypoints", str(sim / f"{c}.jsonl")]
    assert main(args) == 0
    assert main(["evaluate", str(tmp_path / "fuse" / "positions.csv"), "--truth", str(sim / "truth.csv"),
                 "-o", str(tmp_path / "rep")]) == 0
    assert last_line(capsys).startswith("summary: MODA=")
    res = json.loads((tmp_path / "rep" / "trajectory.json").read_text())
    assert res["recall"] > 0.7
