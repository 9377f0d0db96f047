"""Floor position and elevation of an upright person from several keypoints (thesis section 3.6, generalised).

The thesis solves for the feet elevation ``dz`` from two points (feet and head) with the same x, y and a known
height difference (eqs. 3.24-3.28) and found it unstable. Here every keypoint i of an upright person, with known
height ``h_i`` above the feet, lies at ``P_i = (x, y, dz + h_i)``. With the undistorted normalised image
coordinates ``(a_i, b_i)`` of keypoint i and world->camera ``R = [r1; r2; r3]``, ``t``, the pinhole gives two
equations that are LINEAR in the unknowns ``q = (x, y, dz)``::

    (r1 - a_i r3) . P_i + (t1 - a_i t3) = 0
    (r2 - b_i r3) . P_i + (t2 - b_i t3) = 0,      P_i = (x, y, dz) + (0, 0, h_i)

so ``A q = b`` with 2N rows. Each row is an algebraic error equal to (pixel error) x depth / f, so rows are
re-weighted by ``f / depth_i`` (depth from the previous solution) to approximate pixel residuals, then refined
by Gauss-Newton on the true pixel reprojection error (with distortion; analytic Jacobian from
``cv2.projectPoints``). Covariance: ``pixel_sigma^2 (J^T W J)^-1`` with J the (2N, 3) pixel Jacobian and W the
keypoint weights.

Shape contracts (no Camera object needed for the core :func:`solve_elevation_normalized`)::

    ab (N, 2) normalised undistorted coords, heights (N,) m, R (3, 3), t (3,) m, weights (N,) -> q (3,)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from occpos.camera.model import Camera
from occpos.errors import CalibrationError, InputError

_GN_ITERS = 10          # Gauss-Newton iterations (converges in 2-3 from the linear start; chosen here)
_MIN_HEIGHT_SPAN = 0.05  # m: keypoint heights must span this much, else x, y and dz are not separable


@dataclass
class ElevationResult:
    """``xy`` (2,) floor position (m), ``dz`` feet elevation (m), ``cov`` (3, 3) over (x, y, dz) in m^2,
    ``residuals_px`` (N,) reprojection error per keypoint (NaN for unused ones), ``n_used`` keypoints."""

    xy: np.ndarray
    dz: float
    cov: np.ndarray
    residuals_px: np.ndarray
    n_used: int = 0
    rms_px: float = float("nan")

    @property
    def sigma(self) -> np.ndarray:
        """(3,) standard deviations of (x, y, dz) in metres."""
        return np.sqrt(np.clip(np.diag(self.cov), 0, None))


def _linear_system(ab: np.ndarray, heights: np.ndarray, R: np.ndarray, t: np.ndarray,
                   offsets: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(N, 2), (N,), (3, 3), (3,), offsets (N, 2) | None -> A (2N, 3), b (2N,): rows u (even), v (odd)."""
    a, bb = ab[:, 0:1], ab[:, 1:2]
    g_u = R[0][None, :] - a * R[2][None, :]          # (N, 3): coefficient of P_i in the u equation
    g_v = R[1][None, :] - bb * R[2][None, :]
    c_u = t[0] - a[:, 0] * t[2]                      # (N,)
    c_v = t[1] - bb[:, 0] * t[2]
    # g . P_i = g_x (x + ox_i) + g_y (y + oy_i) + g_z (dz + h_i)
    off = np.zeros((len(ab), 2)) if offsets is None else offsets
    known = np.c_[off, heights]                      # (N, 3) known part of P_i
    A = np.empty((2 * len(ab), 3))
    A[0::2], A[1::2] = g_u, g_v
    b = np.empty(2 * len(ab))
    b[0::2] = -(c_u + np.sum(g_u * known, axis=1))
    b[1::2] = -(c_v + np.sum(g_v * known, axis=1))
    return A, b


def solve_elevation_normalized(ab: np.ndarray, heights: np.ndarray, R: np.ndarray, t: np.ndarray,
                               weights: np.ndarray | None = None, iters: int = 3,
                               offsets: np.ndarray | None = None) -> np.ndarray:
    """Camera-free core: (N, 2) normalised coords, (N,) heights -> q = (x, y, dz) (3,) by iteratively
    depth-reweighted linear least squares (weights (N,) relative inverse variances, offsets (N, 2) m)."""
    ab = np.asarray(ab, float)
    h = np.asarray(heights, float)
    w = np.ones(len(ab)) if weights is None else np.asarray(weights, float)
    off = np.zeros((len(ab), 2)) if offsets is None else np.asarray(offsets, float)
    A, b = _linear_system(ab, h, R, t, off)
    depth = np.ones(len(ab))
    q = np.zeros(3)
    for _ in range(max(1, iters)):
        s = np.repeat(np.sqrt(w) / depth, 2)         # algebraic error ~ pixel error x depth / f
        q, *_ = np.linalg.lstsq(A * s[:, None], b * s, rcond=None)
        P = np.c_[q[0] + off[:, 0], q[1] + off[:, 1], q[2] + h]
        d = P @ R[2] + t[2]
        if np.any(d <= 0):
            break
        depth = d / np.median(d)
    return q


def solve_elevation(camera: Camera, uv, heights, weights=None, pixel_sigma: float = 1.0,
                    refine: bool = True, offsets=None) -> ElevationResult:
    """Floor position (x, y) and feet elevation dz of one upright person from N keypoints.

    Args:
        camera: posed camera.
        uv: (N, 2) keypoint pixels in the original (distorted) image; NaN rows are ignored.
        heights: (N,) keypoint heights above the feet (m), e.g. body ratios x person height.
        weights: (N,) relative inverse pixel variances (keypoint i has sigma ``pixel_sigma / sqrt(w_i)``);
            0 ignores a keypoint. None = all 1.
        pixel_sigma: pixel noise of a weight-1 keypoint (px), propagated into ``cov``.
        refine: Gauss-Newton on the pixel reprojection error after the linear solution.
        offsets: (N, 2) known world xy offset (m) of each keypoint from the feet position (e.g. a body-model
            floor bias, thesis eq. 4.7): keypoint i is at (x + ox_i, y + oy_i, dz + h_i). None = all zero.

    Returns:
        :class:`ElevationResult` with xy (2,), dz, cov (3, 3) over (x, y, dz), residuals_px (N,).

    Raises:
        InputError: shapes do not match. CalibrationError: fewer than 2 usable keypoints, heights spanning
        < 5 cm, or a singular geometry (x, y, dz not separable).
    """
    uv = np.asarray(uv, float)
    h = np.asarray(heights, float).ravel()
    if uv.ndim != 2 or uv.shape[1] != 2 or h.shape != (uv.shape[0],):
        raise InputError(f"solve_elevation: expected uv (N, 2) and heights (N,), got {uv.shape} and {h.shape}")
    n = len(h)
    w = np.ones(n) if weights is None else np.asarray(weights, float).ravel()
    if w.shape != (n,):
        raise InputError(f"solve_elevation: weights must be (N,) = ({n},), got {w.shape}")
    use = np.isfinite(uv).all(axis=1) & np.isfinite(h) & np.isfinite(w) & (w > 0)
    if use.sum() < 2:
        raise CalibrationError(f"solve_elevation: {int(use.sum())} usable keypoint(s); need >= 2 at different "
                               "heights")
    if np.ptp(h[use]) < _MIN_HEIGHT_SPAN:
        raise CalibrationError(f"solve_elevation: keypoint heights span {np.ptp(h[use]):.3f} m; need >= "
                               f"{_MIN_HEIGHT_SPAN} m to separate position and elevation")
    off_all = np.zeros((n, 2)) if offsets is None else np.asarray(offsets, float)
    if off_all.shape != (n, 2):
        raise InputError(f"solve_elevation: offsets must be (N, 2) = ({n}, 2), got {off_all.shape}")
    U, H, W, OFF = uv[use], h[use], w[use], off_all[use]
    ab = camera.undistort(U)
    R, t = camera.R, camera.tvec
    q = solve_elevation_normalized(ab, H, R, t, W, offsets=OFF)
    sw = np.repeat(np.sqrt(W), 2)
    rvec, K, dist = camera.rvec.reshape(3, 1), camera.K, camera.dist

    def project(qq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """q -> (N, 2) pixels and the (2N, 3) Jacobian d(u, v)/d(x, y, dz) (rows u0, v0, u1, ...)."""
        import cv2

        P = np.c_[qq[0] + OFF[:, 0], qq[1] + OFF[:, 1], qq[2] + H]
        uvp, jac = cv2.projectPoints(P.reshape(-1, 1, 3), rvec, t.reshape(3, 1), K, dist)
        # X_cam = R P + t, and dP/dq = I for every keypoint: d(uv)/dq = d(uv)/dt @ R (jac columns 3:6 = tvec)
        return uvp.reshape(-1, 2), jac[:, 3:6] @ R

    uvp, J = project(q)
    if refine:
        for _ in range(_GN_ITERS):
            r = (U - uvp).ravel()
            if not (np.all(np.isfinite(r)) and np.all(np.isfinite(J))):
                break
            step, *_ = np.linalg.lstsq(J * sw[:, None], r * sw, rcond=None)
            q = q + step
            uvp, J = project(q)
            if np.linalg.norm(step) < 1e-7:
                break
    in_front = (np.c_[q[0] + OFF[:, 0], q[1] + OFF[:, 1], q[2] + H] @ R[2] + t[2]) > 0
    if not in_front.all():
        raise CalibrationError("solve_elevation: the solution puts keypoints behind the camera")
    JtWJ = (J * (sw ** 2)[:, None]).T @ J
    if not np.all(np.isfinite(JtWJ)) or np.linalg.cond(JtWJ) > 1e12:
        raise CalibrationError("solve_elevation: singular geometry (keypoints do not constrain x, y and dz)")
    cov = pixel_sigma ** 2 * np.linalg.inv(JtWJ)
    res = np.full(n, np.nan)
    res[use] = np.linalg.norm(U - uvp, axis=1)
    rms = float(np.sqrt(np.mean(res[use] ** 2)))
    return ElevationResult(xy=q[:2].copy(), dz=float(q[2]), cov=cov, residuals_px=res, n_used=int(use.sum()),
                           rms_px=rms)
