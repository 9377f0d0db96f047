"""Helpers of the fusion tests: estimates built directly, synthetic cameras, projected keypoints."""

from __future__ import annotations

import cv2
import numpy as np

from occpos.camera.model import Camera
from occpos.estimate.records import PersonEstimate

K_HD = np.array([[1400.0, 0, 959.5], [0, 1400.0, 539.5], [0, 0, 1.0]])  # 1920x1080, ~69 deg HFOV (assumed)


def make_estimate(xy, camera="c1", sigma=0.1, frame=0, time=0.0, **kw) -> PersonEstimate:
    """A PersonEstimate at ``xy`` (m) with an isotropic ``sigma`` (m) covariance."""
    cov = kw.pop("cov", np.eye(2) * sigma ** 2)
    kw.setdefault("height", 1.75)
    kw.setdefault("n_used", 10)
    kp = kw.pop("keypoints", np.zeros((17, 3)))
    return PersonEstimate(xy=np.asarray(xy, float), cov=np.asarray(cov, float), keypoints=kp,
                          camera=camera, frame=frame, time=time, **kw)


def look_at(center, target, name) -> Camera:
    center = np.asarray(center, float)
    fwd = np.asarray(target, float) - center
    fwd /= np.linalg.norm(fwd)
    right = np.cross(fwd, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    down = np.cross(fwd, right)
    R = np.stack([right, down, fwd])
    return Camera(name=name, image_size=(1920, 1080), K=K_HD, dist=np.zeros(5),
                  rvec=cv2.Rodrigues(R)[0].ravel(), tvec=-R @ center)


def ring_cameras(n: int, radius: float = 8.0, height: float = 3.0) -> list[Camera]:
    """``n`` cameras on a circle around the origin, ``height`` m up, looking at the origin."""
    cams = []
    for i in range(n):
        a = 2 * np.pi * i / n + 0.3
        cams.append(look_at([radius * np.cos(a), radius * np.sin(a), height], [0.0, 0.0, 0.0], f"c{i + 1}"))
    return cams


def project_person(cam: Camera, xy, height: float, ratios: np.ndarray, biases: np.ndarray | None = None,
                   noise_px: float = 0.0, rng=None) -> np.ndarray:
    """(17, 3) keypoints (u, v, conf=0.9) of a model person standing at ``xy`` (m)."""
    b = np.zeros((17, 2)) if biases is None else biases
    X = np.c_[np.asarray(xy, float)[None] + b, ratios * height]
    uv = cam.project(X)
    if noise_px and rng is not None:
        uv = uv + rng.normal(0.0, noise_px, uv.shape)
    return np.c_[uv, np.full(17, 0.9)]
