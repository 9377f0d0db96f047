"""Simulated scenes with a ``zones:`` section: written as zones.yaml next to truth.csv, checked by the zone layer;
the shipped scenes/zones_*.yaml load, and one runs simulate -> track -> evaluate --zones end to end."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from occpos.cli import main
from occpos.simulate.scene import load_scene
from occpos.zones.spec import parse_zones, read_zones

ROOT = Path(__file__).resolve().parents[2]
SCENES = sorted((ROOT / "scenes").glob("zones_*.yaml"))
ZONES = {"format": "occpos-zones/1", "approach_speed": 1.6, "stop_time": 0.5, "response_time": 0.2,
         "intrusion": 0.0, "confidence": 0.95, "restart_delay": 2.0, "max_age": 0.5,
         "zones": [{"name": "press", "polygon": [[7.0, 4.0], [8.0, 4.0], [8.0, 5.5], [7.0, 5.5]],
                    "warning_margin": 1.0}]}


def scene(tmp_path: Path, zones) -> Path:
    data = {"name": "z", "fps": 10.0, "frames": 20, "cameras": [{"file": str(ROOT / "calib/thesis_irl_cam.yaml")}],
            "people": [{"id": 1, "start": [4.0, 4.0], "path": [{"to": [7.5, 4.5]}]}], "zones": zones}
    path = tmp_path / "scene.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_an_inline_section_is_written_next_to_truth(tmp_path):
    out = tmp_path / "sim"
    assert main(["simulate", str(scene(tmp_path, ZONES)), "-o", str(out)]) == 0
    zf = read_zones(out / "zones.yaml")
    assert [z.name for z in zf.zones] == ["press"] and zf.separation == pytest.approx(1.12)
    assert yaml.safe_load((out / "scene.yaml").read_text())["zones"] == "zones.yaml"
    assert (out / "truth.csv").is_file()


def test_a_section_path_and_its_moving_pose_file_are_resolved(tmp_path):
    sub = tmp_path / "z"
    sub.mkdir()
    (sub / "pose.csv").write_text("time,x,y,heading\n0,7,4,0\n10,8,4,0\n")
    moving = dict(ZONES, zones=[dict(ZONES["zones"][0], moving={"file": "pose.csv"})])
    (sub / "zones.yaml").write_text(yaml.safe_dump(moving))
    out = tmp_path / "sim"
    assert main(["simulate", str(scene(tmp_path, "z/zones.yaml")), "-o", str(out)]) == 0
    zf = read_zones(out / "zones.yaml")
    assert zf.zones[0].moving.file == (sub / "pose.csv").resolve()


@pytest.mark.parametrize(("zones", "message"), [
    (dict(ZONES, confidence=2.0), "scene.yaml: confidence: expected a number in (0.5, 1)"),
    (dict(ZONES, zones=[dict(ZONES["zones"][0], moving={"file": "nope.csv"})]), "nope.csv: file not found"),
    ([1, 2], "scene.yaml: zones: expected an occpos-zones/1 mapping or the path"),
    ("missing.yaml", "missing.yaml"),
])
def test_a_bad_section_exits_3_with_one_line_before_simulating(tmp_path, capsys, zones, message):
    out = tmp_path / "sim"
    assert main(["simulate", str(scene(tmp_path, zones)), "-o", str(out)]) == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0] and not (out / "truth.csv").exists()


@pytest.mark.parametrize("path", SCENES, ids=lambda p: p.name)
def test_the_shipped_zone_scenes_load_with_valid_zones(path):
    sc = load_scene(path)
    assert sc.zones is not None
    zf = parse_zones(sc.zones.data, sc.zones.source)
    assert zf.zones and sc.occluders                      # every zone scene hides legs behind something


def test_simulate_track_evaluate_zones_end_to_end(tmp_path, capsys):
    """The first 15 s of zones_press (development seed 0): person 1 walks into the press at ~6 s."""
    sim, trk, ev = tmp_path / "sim", tmp_path / "trk", tmp_path / "ev"
    assert main(["simulate", str(ROOT / "scenes/zones_press.yaml"), "-o", str(sim), "--frames", "150"]) == 0
    assert main(["track", "-k", str(sim / "irl.jsonl"), "-c", str(sim / "irl.yaml"), "-o", str(trk), "-q"]) == 0
    assert main(["evaluate", str(trk / "positions.csv"), "--truth", str(sim / "truth.csv"), "--zones",
                 str(sim / "zones.yaml"), "-o", str(ev)]) == 0
    m = json.loads((ev / "zones.json").read_text())["zones"]["press"]
    assert m["truth_onsets"] >= 1 and m["recall"] == 1.0
    assert "zone press: protective-onset recall" in capsys.readouterr().out
