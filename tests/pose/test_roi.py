"""ROI parsing and the automatic ROI from a calibrated camera and a floor area."""

from __future__ import annotations

import numpy as np
import pytest

from occpos.errors import InputError
from occpos.pose.roi import auto_roi, box_edge_points, clip_roi, parse_floor_area, parse_roi, resolve_roi
from testkit import REPO, look_at_camera, shared_path


def test_parse_roi_and_errors():
    assert parse_roi("10,20,300,400") == (10, 20, 300, 400)
    assert parse_roi([0, 0, 5.4, 6]) == (0, 0, 5, 6)
    for bad in ("1,2,3", "a,b,c,d", "10,20,5,400", "-1,0,10,10"):
        with pytest.raises(InputError, match="--roi"):
            parse_roi(bad)
    with pytest.raises(InputError, match="floor"):
        parse_floor_area("0,0,-1,1")


def test_clip_roi():
    assert clip_roi((-5, 10, 900, 600), (768, 576)) == (0, 10, 768, 576)
    with pytest.raises(InputError, match="does not overlap"):
        clip_roi((800, 0, 900, 100), (768, 576))


def _interior_projection(cam, area, max_height, n=20000, seed=0, surface=False):
    """Projections (inside the image) of random points in the box, or on its 12 edges (``surface``)."""
    rng = np.random.default_rng(seed)
    pts = np.c_[rng.uniform(area[0], area[2], n), rng.uniform(area[1], area[3], n),
                rng.uniform(0, max_height, n)]
    if surface:  # snap two of the three coordinates to a face: points on the edges
        lo, hi = np.array([area[0], area[1], 0.0]), np.array([area[2], area[3], max_height])
        for i in range(n):
            free = rng.integers(3)
            for ax in range(3):
                if ax != free:
                    pts[i, ax] = lo[ax] if rng.random() < 0.5 else hi[ax]
    uv = cam.project(pts)
    return uv[cam.in_image(uv)]


def test_auto_roi_contains_every_person_point_and_is_tight():
    cam = look_at_camera([0.0, 0.0, 4.0], [6.0, 0.0, 0.0], size=(1920, 1080))
    area = (4.0, -1.0, 7.0, 1.5)
    roi = auto_roi(cam, area, max_height=2.2, margin_px=0)
    uv = _interior_projection(cam, area, 2.2)
    assert len(uv) > 1000
    assert roi[0] <= uv[:, 0].min() and uv[:, 0].max() < roi[2]
    assert roi[1] <= uv[:, 1].min() and uv[:, 1].max() < roi[3]
    # tight: within 2 px of the extent of points on the box edges (projected independently)
    e = _interior_projection(cam, area, 2.2, n=4000, surface=True)
    assert roi[0] <= e[:, 0].min() and e[:, 0].max() < roi[2] and roi[1] <= e[:, 1].min()
    assert e[:, 0].min() - roi[0] < 2 and roi[2] - e[:, 0].max() < 2.5
    assert e[:, 1].min() - roi[1] < 2 and roi[3] - e[:, 1].max() < 2.5
    assert roi[2] - roi[0] < 1920  # a real crop, not the whole frame
    m = auto_roi(cam, area, max_height=2.2, margin_px=16)
    assert m[0] == max(roi[0] - 16, 0) and m[3] == min(roi[3] + 16, 1080)


def test_auto_roi_with_strong_distortion_and_area_beyond_the_view():
    # barrel lens (thesis Appendix A, k1 = -0.35): far-out points would fold back into the image
    cam = look_at_camera([0.0, 0.0, 3.0], [5.0, 0.0, 0.0], size=(1920, 1080))
    roi = auto_roi(cam, (2.0, -30.0, 8.0, 30.0), margin_px=0)
    uv = _interior_projection(cam, (2.0, -30.0, 8.0, 30.0), 2.2, n=50000)
    assert roi[0] == 0 and roi[2] == 1920  # the area spans the whole width
    assert roi[1] <= uv[:, 1].min() and uv[:, 1].max() < roi[3]


def test_auto_roi_area_around_the_view_and_errors():
    cam = look_at_camera([0.0, 0.0, 4.0], [6.0, 0.0, 0.0], size=(1280, 720))
    assert auto_roi(cam, (-100, -100, 100, 100)) == (0, 0, 1280, 720)  # reaches behind the camera
    assert auto_roi(cam, (1.0, -200, 400, 200), margin_px=0)[2] == 1280  # surrounds the view
    with pytest.raises(InputError, match="behind"):
        auto_roi(cam, (-20, -1, -10, 1))
    with pytest.raises(InputError, match="not visible"):
        auto_roi(cam, (5, 60, 6, 61))
    with pytest.raises(InputError, match="camera"):
        resolve_roi((1280, 720), floor_area=(0, 0, 1, 1))
    assert resolve_roi((1280, 720)) is None
    assert resolve_roi((1280, 720), roi="0,0,2000,100") == (0, 0, 1280, 100)


def test_box_edges_cover_corners():
    pts = box_edge_points((0, 0, 1, 2), 2.2, n=5)
    assert pts.shape == (60, 3)
    assert {tuple(p) for p in pts} >= {(0, 0, 0), (1, 2, 2.2), (1, 0, 2.2)}


def test_pets_tracking_area_roi_contains_annotated_people():
    """Real camera: the ROI of the PETS tracking area contains the annotated boxes of people inside it."""
    import xml.etree.ElementTree as ET

    from occpos.camera.model import Camera

    xml = shared_path("pets2009-s2l1", "annotations", "PETS2009-S2L1-cropped.xml")
    foot = shared_path("pets2009-s2l1", "DERIVED_footpoint_world_View001.csv")
    cam = Camera.load(REPO / "calib" / "pets2009_view001.yaml")
    boxes, keys = [], set()
    for fr in ET.parse(xml).getroot().iter("frame"):
        for o in fr.iter("object"):
            b = o.find("box")
            h, w, xc, yc = (float(b.get(k)) for k in ("h", "w", "xc", "yc"))
            boxes.append((xc - w / 2, yc - h / 2, xc + w / 2, yc + h / 2))
            keys.add((int(fr.get("number")), int(o.get("id"))))
    d = np.genfromtxt(foot, delimiter=",", names=True)
    inside = np.array([(int(f), int(i)) in keys for f, i in zip(d["frame"], d["id"], strict=True)])
    x, y = d["X_mm"][inside] / 1000, d["Y_mm"][inside] / 1000
    area = (x.min(), y.min(), x.max(), y.max())
    roi = auto_roi(cam, area)
    b = np.array(boxes)
    # box tops of tall people can exceed 2.2 m only through annotation slack: allow 5 px
    assert roi[0] <= b[:, 0].min() + 5 and roi[1] <= b[:, 1].min() + 5
    assert roi[2] >= b[:, 2].max() - 5 and roi[3] >= b[:, 3].max() - 5
    assert (roi[2] - roi[0]) * (roi[3] - roi[1]) < 0.8 * 768 * 576  # and it saves pixels
