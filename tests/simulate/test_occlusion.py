"""Ray-box slab test and vertical planes: hand-computed segments (arithmetic in the comments)."""

from __future__ import annotations

import numpy as np

from occpos.simulate.occlusion import occluded
from occpos.simulate.scene import Occluder

BOX = Occluder("box", lo=np.array([1.0, -1.0, 0.0]), hi=np.array([2.0, 1.0, 1.0]))


def test_box_hand_cases():
    c = np.array([0.0, 0.0, 1.5])
    pts = np.array([
        [3.0, 0.0, 0.5],   # x = 3t, z = 1.5 - t: inside x in [1, 2] for t in [1/3, 2/3], z <= 1 for t >= 0.5 -> hit
        [3.0, 0.0, 1.4],   # z = 1.5 - 0.1 t >= 1.43 > 1 everywhere -> visible
        [3.0, 4.0, 0.5],   # y = 4t <= 1 needs t <= 0.25 but x >= 1 needs t >= 1/3 -> visible
        [1.5, 0.0, 0.5],   # the keypoint itself inside the box -> hidden
        [0.5, 0.0, 0.2],   # in front of the box (x < 1) -> visible
        [-3.0, 0.0, 0.0],  # behind the camera's side, away from the box -> visible
    ])
    np.testing.assert_array_equal(occluded(c, pts, [BOX]), [True, False, False, True, False, False])


def test_point_on_face_is_visible():
    c = np.array([0.0, 0.0, 0.5])
    assert not occluded(c, np.array([[1.0, 0.0, 0.5]]), [BOX])[0]  # t = 1 exactly at the near face


def test_plane_hand_cases():
    pl = Occluder("plane", a=np.array([1.0, -1.0]), b=np.array([1.0, 1.0]), z=(0.0, 1.0))
    c = np.array([0.0, 0.0, 2.0])
    pts = np.array([
        [1.5, 0.0, 0.0],   # crosses x = 1 at t = 2/3, z = 2 - 2 * 2/3 = 0.667 in [0, 1], y = 0 -> hit
        [3.0, 0.0, 0.0],   # t = 1/3, z = 2 - 2/3 = 1.333 > 1 -> visible
        [1.5, 3.0, 0.0],   # t = 2/3, y = 2 outside [-1, 1] -> visible
        [0.8, 0.0, 0.0],   # does not reach the plane -> visible
    ])
    np.testing.assert_array_equal(occluded(c, pts, [pl]), [True, False, False, False])


def test_time_windows():
    box = Occluder("box", lo=BOX.lo, hi=BOX.hi, windows=[(1.0, 2.0)])
    c = np.array([0.0, 0.0, 1.5])
    pts = np.array([[3.0, 0.0, 0.5]] * 3)
    np.testing.assert_array_equal(occluded(c, pts, [box], np.array([0.5, 1.5, 2.5])), [False, True, False])


def test_matches_dense_sampling():
    """Random segments against a brute-force test (400 samples on the segment), away from grazing cases."""
    rng = np.random.default_rng(3)
    c = np.array([-2.0, 0.3, 3.0])
    pts = np.c_[rng.uniform(0, 4, 3000), rng.uniform(-2, 2, 3000), rng.uniform(0, 2, 3000)]
    got = occluded(c, pts, [BOX])
    t = np.linspace(0, 1, 401)[1:-1]
    seg = c + t[None, :, None] * (pts - c)[:, None, :]                          # (N, S, 3)
    margin = 0.02                                                                # m
    inside_strict = np.all((seg > BOX.lo + margin) & (seg < BOX.hi - margin), axis=2).any(axis=1)
    near = np.all((seg > BOX.lo - margin) & (seg < BOX.hi + margin), axis=2).any(axis=1)
    assert np.all(got[inside_strict])          # clearly through the box -> hidden
    assert not np.any(got[~near])              # clearly missing the box -> visible
    assert inside_strict.sum() > 100 and (~near).sum() > 100
