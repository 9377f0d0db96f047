"""`occpos simulate` on the shipped scenes (short) and its errors."""

from __future__ import annotations

from pathlib import Path

import pytest

from occpos.cli import main

REPO = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("name", ["thesis_static", "thesis_occluded", "thesis_walk", "thesis_bias", "crossing",
                                  "wildtrack_multicam"])
def test_simulate_shipped_scene(name, tmp_path, capsys):
    out = tmp_path / name
    assert main(["simulate", str(REPO / "scenes" / f"{name}.yaml"), "-o", str(out), "--seed", "3",
                 "--frames", "30"]) == 0
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert last.startswith(f"summary: scene={name} seed=3")
    assert (out / "truth.csv").read_text().startswith("frame,id,x,y,time,z,height\n")
    assert (out / "scene.yaml").exists()
    cams = sorted(p.stem for p in out.glob("*.jsonl"))
    assert cams and all((out / f"{c}.yaml").exists() for c in cams)
    if name in ("thesis_static", "thesis_occluded", "thesis_bias"):
        assert (out / "visits.csv").read_text().startswith("landmark,start_frame,end_frame")
        assert (out / "landmarks.csv").exists()
    # the written scene copy reproduces the run from OUTDIR
    again = tmp_path / "again"
    assert main(["simulate", str(out / "scene.yaml"), "-o", str(again)]) == 0   # seed and frames in the copy
    for c in cams:
        assert (again / f"{c}.jsonl").read_bytes() == (out / f"{c}.jsonl").read_bytes()


def test_simulate_errors(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("fps: 10\nframes: 5\ncameras: [{file: nowhere.yaml}]\n")
    assert main(["simulate", str(bad), "-o", str(tmp_path / "o")]) == 3
    err = capsys.readouterr().err
    assert "nowhere.yaml" in err and err.count("\n") == 1
    assert main(["simulate", str(tmp_path / "missing.yaml"), "-o", str(tmp_path / "o")]) == 3
