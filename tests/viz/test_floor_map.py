"""Top-down map: trajectories land where their metres say, the camera view is drawn, landmarks parse."""

from __future__ import annotations

import numpy as np
import pytest

from occpos.errors import InputError
from occpos.viz.floor_map import load_landmarks, render_map, view_footprint, write_map
from occpos.viz.overlay import track_colour


def test_trajectory_pixels_at_their_metres(tmp_path, thesis_camera):
    rows = [{"track_id": 3, "x": 2.0 + 0.1 * i, "y": 4.0, "predicted": False} for i in range(31)]  # 2..5 m
    extent = (0.0, 0.0, 10.0, 10.0)
    img = render_map(rows, [thesis_camera], [("L1", 6.0, 6.0)], extent=extent)
    ppm = (img.shape[1] - 1) / 10.0
    colour = np.array(track_colour(3))
    u, v = int(round(3.5 * ppm)), int(round((10.0 - 4.0) * ppm))  # x = 3.5 m on the y = 4 m line
    patch = img[v - 2:v + 3, u - 2:u + 3].reshape(-1, 3)
    assert np.any(np.all(np.abs(patch.astype(int) - colour) < 30, axis=1))
    v2 = int(round((10.0 - 8.0) * ppm))  # nothing of the track at y = 8 m
    assert not np.any(np.all(np.abs(img[v2 - 2:v2 + 3, u - 2:u + 3].reshape(-1, 3).astype(int) - colour) < 30,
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
