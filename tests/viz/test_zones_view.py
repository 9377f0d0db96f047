"""``occpos zones show``: the floor map and the camera views; the polygon lands at its projected pixels, the
offset curves lie at S and S + warning_margin, and coverage names what no camera sees."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from occpos.cli import main
from occpos.viz.zones_view import COVERAGE_BGR, ZONE_BGR, densify, offset_curve, seen_by_any, zone_curves
from occpos.zones.geometry import PolygonSet, nearest
from occpos.zones.spec import read_zones
from testkit import look_at_camera

SQUARE = [[2.0, -0.5], [3.0, -0.5], [3.0, 0.5], [2.0, 0.5]]


def files(tmp_path, size=(640, 480)):
    zones = tmp_path / "zones.yaml"
    zones.write_text("format: occpos-zones/1\napproach_speed: 1.6\nstop_time: 0.5\nresponse_time: 0.2\n"
                     "intrusion: 0.0\nconfidence: 0.95\nrestart_delay: 2.0\nmax_age: 0.5\nzones:\n"
                     f"  - name: press\n    polygon: {SQUARE}\n    warning_margin: 1.0\n")
    K = np.array([[500.0, 0, 319.5], [0, 500.0, 239.5], [0, 0, 1]])
    cam = look_at_camera([-3.0, 0.0, 4.0], [2.5, 0.0, 0.0], K=K, size=size, name="cam")
    cam.save(tmp_path / "cam.yaml")
    frame = tmp_path / "frame.png"
    cv2.imwrite(str(frame), np.zeros((size[1], size[0], 3), np.uint8))
    return zones, cam, frame


def test_show_writes_the_map_and_the_camera_view_and_the_polygon_lands_at_its_pixels(tmp_path, capsys):
    zones, cam, frame = files(tmp_path)
    out = tmp_path / "show.png"
    assert main(["zones", "show", str(zones), "--camera", str(tmp_path / "cam.yaml"), "--image", str(frame),
                 "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert "zone press: protective distance S = 1.120 m, warning to 2.120 m" in text and "no PL/SIL" in text
    assert cv2.imread(str(out)) is not None
    view = cv2.imread(str(tmp_path / "show_cam.png")).astype(int)
    edge_mid = (np.array(SQUARE) + np.roll(SQUARE, -1, axis=0)) / 2
    uv = np.round(cam.project(np.c_[edge_mid, np.zeros(4)])).astype(int)
    for u, v in uv:                                       # the zone colour within 1 px of each projected point
        patch = view[v - 1:v + 2, u - 1:u + 2].reshape(-1, 3)
        assert np.min(np.abs(patch - np.array(ZONE_BGR)).sum(axis=1)) < 60, (u, v)
    away = np.round(cam.project([[2.5, 0.0, 0.0]])).astype(int)[0]   # the zone's centre: not drawn on
    assert view[away[1], away[0]].tolist() == [0, 0, 0]


def test_the_offset_curves_lie_at_s_and_s_plus_the_warning_margin(tmp_path):
    zones, cam, _ = files(tmp_path)
    zf = read_zones(zones)
    (c,) = zone_curves(zf, [cam])
    polys = PolygonSet.from_polygons([np.array(SQUARE)])
    for curve, r in ((c.protective, 1.12), (c.warning, 2.12)):
        d = nearest(polys, densify(curve, 4)).d[:, 0]
        assert np.all(np.abs(d - r) < 0.005)              # chords of 16 segments per quarter circle
    assert np.array_equal(offset_curve(np.array(SQUARE), 0.0), np.array(SQUARE))


def test_coverage_marks_what_no_camera_sees(tmp_path):
    zones, _, _ = files(tmp_path)
    narrow = look_at_camera([-3.0, 0.0, 4.0], [2.5, 0.0, 0.0], K=np.array([[2000.0, 0, 319.5], [0, 2000.0, 239.5],
                                                                            [0, 0, 1]]), size=(640, 480))
    (c,) = zone_curves(read_zones(zones), [narrow])
    assert 0.0 <= c.seen_share < 0.5 and len(c.unseen) > 0
    assert not seen_by_any([narrow], c.unseen).any()


@pytest.mark.parametrize(("extra", "code", "message"), [
    (["--image", "frame.png", "--image", "frame.png"], 2, "2 images for 1 cameras"),
    (["--image", "nope.png"], 3, "nope.png: cannot read as an image"),
    (["--image", "small.png"], 3, "small.png: expected 640 x 480 px (the image size of camera cam), got 10 x 10"),
])
def test_bad_images_exit_with_one_line(tmp_path, capsys, extra, code, message):
    zones, _, _ = files(tmp_path)
    cv2.imwrite(str(tmp_path / "small.png"), np.zeros((10, 10, 3), np.uint8))
    args = [a if not a.endswith(".png") else str(tmp_path / a) for a in extra]
    assert main(["zones", "show", str(zones), "--camera", str(tmp_path / "cam.yaml"), *args, "-o",
                 str(tmp_path / "o.png")]) == code
    assert message in capsys.readouterr().err


def test_a_moving_zone_is_drawn_at_its_pose(tmp_path):
    zones, cam, _ = files(tmp_path)
    (tmp_path / "pose.csv").write_text("time,x,y,heading\n0,0,0,0\n10,1,0,0\n")
    zones.write_text(zones.read_text() + "    moving: {file: pose.csv}\n")
    (c,) = zone_curves(read_zones(zones), [cam], time=5.0)
    assert c.polygon == pytest.approx(np.array(SQUARE) + [0.5, 0.0]) and "t = 5 s" in c.note
    assert main(["zones", "show", str(zones), "--camera", str(tmp_path / "cam.yaml"), "-o",
                 str(tmp_path / "m.png"), "--time", "5"]) == 0


def test_a_second_camera_footprint_is_drawn_on_the_first_cameras_frame(tmp_path):
    zones, cam, frame = files(tmp_path)
    other = look_at_camera([8.0, 0.0, 4.0], [2.5, 0.0, 0.0], K=np.array([[500.0, 0, 319.5], [0, 500.0, 239.5],
                                                                          [0, 0, 1]]), size=(640, 480), name="b")
    other.save(tmp_path / "b.yaml")
    out = tmp_path / "two.png"
    assert main(["zones", "show", str(zones), "--camera", str(tmp_path / "cam.yaml"), "--camera",
                 str(tmp_path / "b.yaml"), "--image", str(frame), "-o", str(out)]) == 0
    view = cv2.imread(str(tmp_path / "two_cam.png")).astype(int)
    blue = np.abs(view - np.array(COVERAGE_BGR)).sum(axis=2) < 60
    assert blue.sum() > 100                                # camera b's footprint, as camera cam sees it
    alone = cv2.imread(str(tmp_path / "two.png"))
    assert alone is not None and not (tmp_path / "two_b.png").exists()   # no --image for b: no view of b
