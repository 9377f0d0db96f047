"""occpos.zones.coverage: the floor band around a zone and which cameras see it."""

from __future__ import annotations

import numpy as np

from occpos.zones.coverage import band_samples, seen, zone_coverage
from occpos.zones.spec import Zone
from testkit import look_at_camera

SQUARE = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]])


def test_band_samples_cover_the_polygon_and_its_surroundings_only():
    xy, d = band_samples(SQUARE, reach=1.0, step=0.1)
    assert np.all(d <= 1.0) and np.any(d == 0) and d.max() > 0.95
    inside = (xy[:, 0] >= 0) & (xy[:, 0] <= 2) & (xy[:, 1] >= 0) & (xy[:, 1] <= 2)
    assert np.all(d[inside] == 0)
    # a band of width 1 m around a 2 m square: area 4 + 4 * 2 * 1 + pi * 1^2 = 15.14 m^2, 100 samples / m^2
    assert abs(len(xy) - 1514) < 120


def test_seen_needs_the_point_in_front_of_the_camera_and_inside_the_image():
    cam = look_at_camera([1.0, -6.0, 4.0], [1.0, 1.0, 0.0], size=(1920, 1080), name="c")
    pts = np.array([[1.0, 1.0], [1.0, -10.0], [40.0, 1.0]])  # in view, behind the camera, far to the side
    assert seen(cam, pts).tolist() == [True, False, False]
    uv = cam.project(np.array([[1.0, 1.0, 0.0]]))[0]
    margin = float(min(uv[0], uv[1], 1920 - uv[0], 1080 - uv[1])) + 1.0
    assert not seen(cam, pts[:1], margin_px=margin)[0]  # the margin moves the border inward


def test_two_cameras_cover_what_neither_covers_alone():
    left = look_at_camera([-3.0, 1.0, 3.0], [-0.5, 1.0, 0.0], size=(640, 480), name="left")
    right = look_at_camera([5.0, 1.0, 3.0], [2.5, 1.0, 0.0], size=(640, 480), name="right")
    zone = Zone("z", SQUARE, 0.5)
    alone = [zone_coverage([zone], [1.0], [c], 0.1)[0].blind(1.0)[0] for c in (left, right)]
    both = zone_coverage([zone], [1.0], [left, right], 0.1)[0]
    assert min(alone) > 0 and both.blind(1.0)[0] < min(alone)
    assert set(both.covering) == {"left", "right"}
    assert zone_coverage([zone], [1.0], [], 0.1)[0].blind(1.0)[0] == 1.0  # no camera: nothing seen
