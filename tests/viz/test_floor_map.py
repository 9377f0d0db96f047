"""Top-down map: trajectories land where their metres say, the camera view is drawn, landmarks parse."""

from __future__ import annotations

import numpy as np
import pytest

from occpos.errors import InputError
from occpos.viz.floor_map import load_landmarks, map_frame, render_map, view_footprint, write_map
from occpos.viz.labels import draw_labels, overlaps
from occpos.viz.overlay import track_colour


def _map_px(f, xy):
    """World m -> pixel of the whole image (the map area sits at the module's margins)."""
    from occpos.viz import floor_map

    return f.px(xy)[0] + [floor_map._LEFT, floor_map._TOP]


def test_trajectory_pixels_at_their_metres(tmp_path, thesis_camera):
    rows = [{"track_id": 3, "x": 2.0 + 0.1 * i, "y": 4.0, "predicted": False} for i in range(31)]  # 2..5 m
    extent = (0.0, 0.0, 10.0, 10.0)
    img = render_map(rows, [thesis_camera], [("L1", 6.0, 6.0)], extent=extent)
    f = map_frame([], extent)
    colour = np.array(track_colour(3))
    u, v = _map_px(f, [3.5, 4.0])  # x = 3.5 m on the y = 4 m line
    patch = img[v - 2:v + 3, u - 2:u + 3].reshape(-1, 3)
    assert np.any(np.all(np.abs(patch.astype(int) - colour) < 30, axis=1))
    u2, v2 = _map_px(f, [3.5, 8.0])  # nothing of the track at y = 8 m
    assert not np.any(np.all(np.abs(img[v2 - 2:v2 + 3, u2 - 2:u2 + 3].reshape(-1, 3).astype(int) - colour) < 30,
                             axis=1))
    p = write_map(tmp_path / "m.png", rows, [thesis_camera])
    assert p.stat().st_size > 1000 and not (tmp_path / "m.png.tmp").exists()


def test_view_footprint_on_floor_in_front_of_camera(thesis_camera):
    fp = view_footprint(thesis_camera, max_range=20.0)
    c = thesis_camera.center[:2]
    d = np.linalg.norm(fp - c, axis=1)
    assert np.all(d <= 20.0 + 1e-6)
    assert np.all(fp[:, 0] > c[0] - 0.5)  # the thesis camera looks along +x


def test_landmarks_csv(tmp_path):
    p = tmp_path / "lm.csv"
    p.write_text("name,x,y\nA,1.0,2.0\nB,3,4\n")
    assert load_landmarks(p) == [("A", 1.0, 2.0), ("B", 3.0, 4.0)]
    p.write_text("name,x,y\nA,one,2\n")
    with pytest.raises(InputError, match=r"lm.csv:2"):
        load_landmarks(p)
    p.write_text("name,u,v\nA,1,2\n")
    with pytest.raises(InputError, match="x,y"):
        load_landmarks(p)


def test_landmarks_project_format():
    """The map reads the project's landmark format (id,x,y,z with comments), the same reader as calibration."""
    from testkit import REPO

    lm = load_landmarks(REPO / "landmarks" / "irl_lab.csv")
    assert len(lm) == 8 and all(isinstance(i, str) for i, _, _ in lm)
    assert lm[0][0] == "21" and lm[0][1:] == pytest.approx((4.712, 1.999), abs=1e-3)


def _walk(tid=1, n=61, dt=1.0, y=4.0, predicted=(), cov=0.01):
    """A track walking along +x from x = 1 m at 0.1 m per sample, one sample per ``dt`` s."""
    return [{"track_id": tid, "time": i * dt, "x": 1.0 + 0.1 * i, "y": y, "cov_xx": cov, "cov_xy": 0.0,
             "cov_yy": cov, "predicted": i in predicted} for i in range(n)]


def _has(img, uv, colour, tol=30, r=1):
    u, v = int(uv[0]), int(uv[1])
    patch = img[v - r:v + r + 1, u - r:u + r + 1].reshape(-1, 3).astype(int)
    return bool(np.any(np.all(np.abs(patch - np.array(colour)) < tol, axis=1)))


EXT = (0.0, 0.0, 10.0, 8.0)


def test_coasting_points_are_visible():
    """A coasting sample is a white dot ringed in the track's colour, 4 px out: visible beside the 2 px line
    (the old white dots on the line vanished on the white map)."""
    img = render_map(_walk(n=41, predicted={20}), extent=EXT, n_ellipses=0, tail_s=1e3)
    f = map_frame([], EXT)
    u, v = _map_px(f, [3.0, 4.0])
    colour = track_colour(1)
    assert _has(img, (u, v - 4), colour, r=0) and _has(img, (u, v + 4), colour, r=0)
    assert (img[v, u] == 255).all()
    u2, v2 = _map_px(f, [2.0, 4.0])          # a measured sample: only the line, nothing 3 px off it
    assert not _has(img, (u2, v2 - 4), colour, tol=60, r=0)


def test_95_percent_ellipses_at_a_few_times():
    sigma = 0.25
    img = render_map(_walk(n=41, cov=sigma ** 2), extent=EXT, n_ellipses=3, tail_s=1e3)
    f = map_frame([], EXT)
    r95 = 2.4477 * sigma  # m
    colour = track_colour(1)
    for x in (1.0, 3.0, 5.0):                # first, middle, last sample
        u, v = _map_px(f, [x, 4.0 + r95])
        assert _has(img, (u, v), colour), x
    u, v = _map_px(f, [2.0, 4.0 + r95])      # no ellipse between them
    assert not _has(img, (u, v), colour)


def test_long_runs_faint_except_the_last_seconds():
    """60 s walk: the last 10 s solid in the track colour, the start only faint."""
    from occpos.viz.floor_map import faint

    img = render_map(_walk(n=61, dt=1.0), extent=EXT, tail_s=10.0, n_ellipses=0)
    f = map_frame([], EXT)
    colour = track_colour(1)
    assert _has(img, _map_px(f, [6.5, 4.0]), colour, tol=25)               # t = 55 s
    early = _map_px(f, [2.5, 4.0])                                         # t = 15 s
    assert not _has(img, early, colour, tol=60) and _has(img, early, faint(colour), tol=40)


def test_map_cropped_to_the_people_camera_as_edge_arrow(thesis_camera):
    """People walk in 3 m x 1 m; the camera stands 20 m away: the map covers the walk (+ 1 m), not the camera,
    and the camera is drawn at the map's edge towards it."""
    from occpos.viz.floor_map import crop_extent, track_paths
    from testkit import look_at_camera

    far = look_at_camera(center=[-20.0, 3.5, 4.0], target=[2.0, 3.5, 0.0], name="far")
    rows = _walk(n=31)
    f = map_frame(crop_extent(track_paths(rows), [], [far]))
    assert (f.x0, f.x1) == (0.0, 5.0) and f.y0 >= 2.0 and f.y1 <= 6.0
    img = render_map(rows, [far])
    cam_px = np.all(np.abs(img.astype(int) - (120, 60, 0)) < 20, axis=2)
    vs, us = np.nonzero(cam_px)
    from occpos.viz import floor_map

    left = floor_map._LEFT
    assert len(us) and us.min() < left + 0.1 * f.W     # on the left edge, where the camera is
    assert img.shape[1] < 1200


def test_map_labels_never_overlap(monkeypatch, thesis_camera):
    """30 tracks ending within 0.3 m, landmarks and the camera: every label drawn is clear of every other."""
    from occpos.viz import floor_map

    placed = []

    def spy(img, labels, **kw):
        boxes = draw_labels(img, labels, **kw)
        placed.append((boxes, img.shape))
        return boxes

    monkeypatch.setattr(floor_map, "draw_labels", spy)
    rng = np.random.default_rng(0)
    rows = [r for t in range(1, 31) for r in _walk(tid=t, n=5, y=4.0 + 0.01 * t)]
    for r in rows:
        r["x"] += rng.normal(0, 0.05)
    lms = [(f"L{i}", 1.2 + 0.1 * i, 4.1) for i in range(5)]
    render_map(rows, [thesis_camera], lms)
    boxes, shape = placed[0]
    ok = np.isfinite(boxes).all(axis=1)
    assert ok.sum() >= 20                    # most labels found room
    b = boxes[ok]
    assert not (overlaps(b, b) & ~np.eye(len(b), dtype=bool)).any()
    assert (b[:, :2] >= 0).all() and (b[:, 2] <= shape[1]).all() and (b[:, 3] <= shape[0]).all()


def test_tick_labels_do_not_crowd():
    """Tick labels are at least 45 px apart at any map size, wider than the widest label at font 0.5."""
    from occpos.viz.floor_map import tick_step
    from occpos.viz.labels import text_size

    for span in (3.0, 10.0, 25.0, 60.0, 200.0):
        f = map_frame([], (0.0, 0.0, span, span / 2))
        step = tick_step(f)
        assert step * f.ppm >= 45 and step * f.ppm > text_size(f"{-int(span)}", 0.5)[0] + 6
