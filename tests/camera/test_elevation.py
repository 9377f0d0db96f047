"""Elevation solver: exact recovery, error vs number of keypoints and camera geometry, covariance honesty."""

from __future__ import annotations

import numpy as np
import pytest

from occpos.camera.elevation import solve_elevation, solve_elevation_normalized
from occpos.errors import CalibrationError, InputError
from testkit import look_at_camera

# Keypoint heights / person height: textbook anthropometry (GUIDE section 3: Drillis & Contini, Winter).
# Order: ankle, eye, knee, shoulder, hip, ankle, eye, knee, shoulder, hip, nose, ear, ear (nested subsets below).
RATIOS = np.array([0.04, 0.936, 0.285, 0.818, 0.53, 0.04, 0.936, 0.285, 0.818, 0.53, 0.92, 0.93, 0.93])
HEIGHT = 1.80   # m
TRUE = np.array([5.0, 5.5, 0.6])  # x, y (m), dz: standing on a 0.6 m platform


def _keypoints(cam, q=TRUE, n=13):
    h = RATIOS[:n] * HEIGHT
    P = np.c_[np.full(n, q[0]), np.full(n, q[1]), q[2] + h]
    return cam.project(P), h


def test_exact_without_noise(thesis_camera):
    uv, h = _keypoints(thesis_camera)
    res = solve_elevation(thesis_camera, uv, h)
    assert np.allclose(res.xy, TRUE[:2], atol=1e-6) and res.dz == pytest.approx(TRUE[2], abs=1e-6)
    assert res.cov.shape == (3, 3) and np.all(np.linalg.eigvalsh(res.cov) > 0)
    assert res.residuals_px.shape == (13,) and np.nanmax(res.residuals_px) < 1e-6
    # camera-free linear core gives the same answer from normalised coordinates
    q = solve_elevation_normalized(thesis_camera.undistort(uv), h, thesis_camera.R, thesis_camera.tvec)
    assert np.allclose(q, TRUE, atol=1e-6)


def _rms_error(cam, n, sigma=1.0, seeds=150):
    uv0, h = _keypoints(cam, n=n)
    errs = []
    preds = []
    for seed in range(seeds):
        uv = uv0 + np.random.default_rng(seed).normal(0, sigma, uv0.shape)
        res = solve_elevation(cam, uv, h, pixel_sigma=sigma)
        errs.append(np.r_[res.xy, res.dz] - TRUE)
        preds.append(res.sigma)
    errs = np.array(errs)
    return np.sqrt(np.mean(errs ** 2, axis=0)), np.mean(preds, axis=0)


def test_error_shrinks_with_more_keypoints(thesis_camera):
    rms = {n: _rms_error(thesis_camera, n)[0] for n in (2, 4, 8, 13)}
    total = [float(np.linalg.norm(rms[n])) for n in (2, 4, 8, 13)]
    assert all(a > b for a, b in zip(total, total[1:], strict=False)), total
    assert total[0] > 1.5 * total[-1]
    dz = [rms[n][2] for n in (2, 4, 8, 13)]
    assert all(a > b for a, b in zip(dz, dz[1:], strict=False)), dz


def test_error_shrinks_with_closer_camera():
    """Same 4 m high camera looking at the person from 12, 8 and 4 m away: closer is better."""
    totals = []
    for dist in (12.0, 8.0, 4.0):
        cam = look_at_camera(center=[TRUE[0] - dist, TRUE[1], 4.0], target=[TRUE[0], TRUE[1], 1.0])
        totals.append(float(np.linalg.norm(_rms_error(cam, 13, seeds=100)[0])))
    assert totals[0] > totals[1] > totals[2], totals


def test_covariance_matches_scatter(thesis_camera):
    rms, pred = _rms_error(thesis_camera, 13, sigma=2.0, seeds=300)
    ratio = rms / pred
    assert np.all((ratio > 0.75) & (ratio < 1.33)), ratio


def test_weights_and_nan_rows(thesis_camera):
    uv, h = _keypoints(thesis_camera)
    uv = uv.copy()
    uv[4] += [40.0, -25.0]          # a wrong keypoint ...
    w = np.ones(13)
    w[4] = 0.0                      # ... given weight 0 is ignored
    uv[7] = np.nan                  # a missing keypoint
    res = solve_elevation(thesis_camera, uv, h, weights=w)
    assert np.allclose(np.r_[res.xy, res.dz], TRUE, atol=1e-5)
    assert res.n_used == 11 and np.isnan(res.residuals_px[[4, 7]]).all()


def test_degenerate_inputs(thesis_camera):
    uv, h = _keypoints(thesis_camera)
    with pytest.raises(CalibrationError, match="usable keypoint"):
        solve_elevation(thesis_camera, uv[:1], h[:1])
    with pytest.raises(CalibrationError, match="heights span"):
        solve_elevation(thesis_camera, uv[[0, 5]], h[[0, 5]])
    with pytest.raises(InputError, match="expected uv"):
        solve_elevation(thesis_camera, uv, h[:3])


def test_offsets_model_keypoints_off_the_vertical(thesis_camera):
    """Keypoints off the feet's vertical (e.g. shoulders, a leaning body): known offsets remove the bias."""
    h = RATIOS * HEIGHT
    off = np.random.default_rng(3).uniform(-0.25, 0.25, (13, 2))
    P = np.c_[TRUE[0] + off[:, 0], TRUE[1] + off[:, 1], TRUE[2] + h]
    uv = thesis_camera.project(P)
    with_off = solve_elevation(thesis_camera, uv, h, offsets=off)
    assert np.allclose(np.r_[with_off.xy, with_off.dz], TRUE, atol=1e-6)
    without = solve_elevation(thesis_camera, uv, h)
    assert np.linalg.norm(np.r_[without.xy, without.dz] - TRUE) > 0.02  # ignoring them biases the answer
    with pytest.raises(InputError, match="offsets"):
        solve_elevation(thesis_camera, uv, h, offsets=off[:3])
