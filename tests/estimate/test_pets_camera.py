"""The shipped PETS 2009 View_001 camera reproduces the Tsai-derived foot points (needs ../shared/data)."""

from __future__ import annotations

import csv
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from occpos.camera.model import Camera

CAMERA = Path(__file__).resolve().parents[2] / "calib" / "pets2009_view001.yaml"


def _box_bottoms(path: Path) -> dict[tuple[int, int], tuple[float, float]]:
    out = {}
    for fr in ET.parse(path).getroot().iter("frame"):
        for ob in fr.iter("object"):
            b = ob.find("box")
            out[(int(fr.get("number")), int(ob.get("id")))] = (float(b.get("xc")),
                                                              float(b.get("yc")) + float(b.get("h")) / 2)
    return out


def test_camera_file_loads_and_matches_dataset_readme():
    cam = Camera.load(CAMERA)
    assert cam.image_size == (768, 576)
    # README of pets2009-s2l1: "Camera centre is about 7.07 m above the ground"
    assert abs(cam.height - 7.07) < 0.01
    assert cam.calibration["extrinsics"]["footpoints_max_mm"] < 1.0


def test_reproduces_derived_footpoints(shared_data):
    root = shared_data("pets2009-s2l1")
    boxes = _box_bottoms(root / "annotations" / "PETS2009-S2L1.xml")
    with (root / "DERIVED_footpoint_world_View001.csv").open() as fh:
        derived = {(int(r["frame"]), int(r["id"])): (float(r["X_mm"]), float(r["Y_mm"]))
                   for r in csv.DictReader(fh)}
    keys = sorted(set(boxes) & set(derived))
    assert len(keys) > 4000
    uv = np.array([boxes[k] for k in keys])
    ref = np.array([derived[k] for k in keys]) / 1000.0
    cam = Camera.load(CAMERA)
    xy = cam.backproject(uv, 0.0)[:, :2]
    err_mm = np.linalg.norm(xy - ref, axis=1) * 1000
    assert err_mm.max() < 1.0, err_mm.max()  # CSV rounding is 0.1 mm; the conversion measured 0.086 mm max
    px = cam.project(np.c_[ref, np.zeros(len(ref))])
    assert np.nanmax(np.linalg.norm(px - uv, axis=1)) < 0.05
