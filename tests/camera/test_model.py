import numpy as np
import pytest

from occpos import Camera
from occpos.errors import InputError


def test_project_backproject_roundtrip_with_distortion(thesis_camera):
    rng = np.random.default_rng(0)
    cam = thesis_camera
    pts = np.c_[rng.uniform(4, 7, 200), rng.uniform(2, 9, 200), rng.uniform(0, 1.9, 200)]
    uv = cam.project(pts)
    assert np.isfinite(uv).all()
    back = cam.backproject(uv, pts[:, 2])
    np.testing.assert_allclose(back, pts, atol=1e-6)


def test_backproject_scalar_plane_and_behind_camera(thesis_camera):
    cam = thesis_camera
    uv = cam.project(np.array([[5.0, 5.0, 0.0], [6.0, 4.0, 0.0]]))
    floor = cam.backproject(uv, 0.0)
    np.testing.assert_allclose(floor[:, :2], [[5.0, 5.0], [6.0, 4.0]], atol=1e-6)
    # a plane above the camera centre is behind every downward ray -> NaN
    above = cam.backproject(uv, cam.height + 1.0)
    assert np.isnan(above).all()


def test_center_matches_construction(thesis_camera):
    np.testing.assert_allclose(thesis_camera.center, [1.0, 5.5, 4.0], atol=1e-9)
    assert thesis_camera.height == pytest.approx(4.0)


def test_project_behind_camera_is_nan(thesis_camera):
    uv = thesis_camera.project(np.array([[-5.0, 5.5, 8.0]]))
    assert np.isnan(uv).all()


def test_rescale_and_size_check(thesis_camera):
    cam = thesis_camera
    with pytest.raises(InputError, match="1920x1080.*960x540"):
        cam.check_size((960, 540))
    half = cam.check_size((960, 540), rescale=True)
    assert half.K[0, 0] == pytest.approx(cam.K[0, 0] / 2)
    # the same world point lands on the (pixel-centre-consistent) half-size pixel
    p = np.array([[5.0, 5.0, 1.0]])
    np.testing.assert_allclose(half.project(p), (cam.project(p) + 0.5) / 2 - 0.5, atol=1e-6)
    with pytest.raises(InputError, match="aspect ratio"):
        cam.check_size((1000, 1000), rescale=True)


def test_camera_without_pose_refuses_geometry():
    cam = Camera("k", (640, 480), np.array([[500, 0, 320], [0, 500, 240], [0, 0, 1.0]]))
    assert not cam.has_pose
    with pytest.raises(InputError, match="no extrinsics"):
        cam.backproject([[1.0, 2.0]], 0.0)


def test_undistort_inverts_distortion(thesis_camera):
    cam = thesis_camera
    rng = np.random.default_rng(1)
    n = np.c_[rng.uniform(-0.6, 0.6, 100), rng.uniform(-0.35, 0.35, 100)]
    import cv2

    uv, _ = cv2.projectPoints(np.c_[n, np.ones(100)].reshape(-1, 1, 3), np.zeros(3), np.zeros(3), cam.K, cam.dist)
    np.testing.assert_allclose(cam.undistort(uv.reshape(-1, 2)), n, atol=1e-7)


def test_bad_intrinsics_rejected():
    with pytest.raises(InputError, match="dist"):
        Camera("x", (640, 480), np.eye(3), dist=[0, 0, 0])
    with pytest.raises(InputError, match="image_size"):
        Camera("x", (0, 480), np.eye(3))
