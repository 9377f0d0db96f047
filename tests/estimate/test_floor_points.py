import numpy as np

from occpos.estimate.floor_points import floor_geometry, projection_jacobian


def test_jacobians_match_finite_differences(thesis_camera):
    cam = thesis_camera
    X = np.array([[5.0, 5.2, 1.6], [6.0, 4.0, 0.1], [4.0, 7.0, 0.9]])
    uv, J = projection_jacobian(cam, X)
    eps = 1e-5
    for k in range(3):
        d = np.zeros(3)
        d[k] = eps
        num = (cam.project(X + d) - cam.project(X - d)) / (2 * eps)
        np.testing.assert_allclose(J[:, :, k], num, atol=1e-3)
    geo = floor_geometry(cam, uv, X[:, 2])
    np.testing.assert_allclose(geo.xyz, X, atol=1e-7)
    for k in range(2):
        d = np.zeros(2)
        d[k] = 1e-3
        num = (cam.backproject(uv + d, X[:, 2])[:, :2] - cam.backproject(uv - d, X[:, 2])[:, :2]) / 2e-3
        np.testing.assert_allclose(geo.dxy_duv[:, :, k], num, atol=1e-6)
    num_z = (cam.backproject(uv, X[:, 2] + 1e-4)[:, :2] - geo.xy) / 1e-4
    np.testing.assert_allclose(geo.dxy_dz, num_z, atol=1e-5)


def test_rays_above_the_horizon_are_invalid(thesis_camera):
    # a pixel at the very top of the image looks above the horizon for a 4 m camera tilted ~40 deg? check the
    # plane at 5 m (above the camera centre): never reached in front of the camera for downward rays
    geo = floor_geometry(thesis_camera, np.array([[960.0, 900.0]]), 5.0)
    assert not geo.valid[0]
