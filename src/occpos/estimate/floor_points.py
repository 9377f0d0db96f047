"""Per-keypoint floor points and their local geometry (vectorised over keypoints).

A keypoint seen at pixel ``uv`` and known to lie at height ``z`` above the floor lies where its undistorted ray
cuts the plane ``Z = z`` (thesis eqs. 3.17-3.23 via :meth:`Camera.backproject`). Its floor point is that
intersection's ``(x, y)``. The estimator also needs how the floor point moves:

- with the pixel (``dxy/duv``, (2, 2)): the inverse of the projection Jacobian ``duv/dxy`` at fixed ``z``;
- with the height (``dxy/dz`` along the ray, (2,)): ``d_xy / d_z`` for the ray direction ``d`` — a point on a ray
  with elevation angle ``e`` moves by ``dz / tan(e)`` horizontally (GUIDE section 3);
- and the projection Jacobians ``duv/dxy`` (2, 2) and ``duv/dz`` (2,) themselves for least squares.

Jacobians come from ``cv2.projectPoints``: it returns ``duv/dtvec``; since ``X_cam = R X_world + t``,
``duv/dX_world = duv/dtvec @ R`` (distortion included).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from occpos.camera.model import Camera

SIGMA_FLOOR = 0.005  # m: floor-plane variance floor in the weights (avoids singular weights), chosen here


@dataclass
class FloorGeometry:
    """Floor points of N pixels on their planes, and local derivatives (rows NaN where the ray misses).

    Attributes:
        xyz: (N, 3) world points (m) on the planes Z = z.
        dxy_duv: (N, 2, 2) floor-point change per pixel (m/px) at fixed z.
        dxy_dz: (N, 2) floor-point change per metre of height error at fixed pixel (m/m).
        duv_dxy: (N, 2, 2) projection Jacobian with respect to x, y (px/m).
        duv_dz: (N, 2) projection Jacobian with respect to z (px/m).
    """

    xyz: np.ndarray
    dxy_duv: np.ndarray
    dxy_dz: np.ndarray
    duv_dxy: np.ndarray
    duv_dz: np.ndarray

    @property
    def xy(self) -> np.ndarray:
        """(N, 2) floor points (m)."""
        return self.xyz[:, :2]

    @property
    def valid(self) -> np.ndarray:
        """(N,) bool: the ray reaches its plane in front of the camera and the Jacobian is invertible."""
        return np.isfinite(self.xyz).all(axis=1) & np.isfinite(self.dxy_duv).all(axis=(1, 2))


def projection_jacobian(camera: Camera, xyz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3) world metres -> (uv (N, 2) px, duv/dX (N, 2, 3) px/m), distortion included; NaN rows behind."""
    import cv2

    xyz = np.asarray(xyz, dtype=np.float64).reshape(-1, 3)
    n = xyz.shape[0]
    uv = np.full((n, 2), np.nan)
    jac = np.full((n, 2, 3), np.nan)
    if n == 0:
        return uv, jac
    ok = np.isfinite(xyz).all(axis=1)
    if ok.any():
        ok &= (camera.world_to_camera(np.where(ok[:, None], xyz, 0.0))[:, 2] > 1e-9)
    if ok.any():
        pts, j = cv2.projectPoints(xyz[ok].reshape(-1, 1, 3), camera.rvec, camera.tvec, camera.K, camera.dist)
        uv[ok] = pts.reshape(-1, 2)
        jac[ok] = j[:, 3:6].reshape(-1, 2, 3) @ camera.R  # duv/dtvec @ R = duv/dX_world
    return uv, jac


def floor_geometry(camera: Camera, uv: np.ndarray, z: np.ndarray | float) -> FloorGeometry:
    """(N, 2) pixels, (N,) or scalar heights (m) -> :class:`FloorGeometry` of the N keypoints."""
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    n = uv.shape[0]
    xyz = camera.backproject(uv, z) if n else np.zeros((0, 3))
    rays = camera.rays(uv) if n else np.zeros((0, 3))
    with np.errstate(divide="ignore", invalid="ignore"):
        dxy_dz = rays[:, :2] / rays[:, 2:3]
    _, jac = projection_jacobian(camera, xyz)
    duv_dxy = jac[:, :, :2]
    duv_dz = jac[:, :, 2]
    dxy_duv = np.full((n, 2, 2), np.nan)
    if n:
        det = duv_dxy[:, 0, 0] * duv_dxy[:, 1, 1] - duv_dxy[:, 0, 1] * duv_dxy[:, 1, 0]
        good = np.isfinite(det) & (np.abs(det) > 1e-12)
        dxy_duv[good] = np.linalg.inv(duv_dxy[good])
    return FloorGeometry(xyz, dxy_duv, dxy_dz, duv_dxy, duv_dz)
