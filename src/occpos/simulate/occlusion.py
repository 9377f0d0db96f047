"""Occlusion of keypoints by world occluders: is the segment camera centre -> keypoint blocked?

Boxes use the slab test (Kay & Kajiya 1986; Williams et al. 2005) on the segment ``C + t (X - C)``,
``t in (0, 1)``: per axis the entry/exit parameters ``(lo - C) / d`` and ``(hi - C) / d``; the segment hits the box
when ``max(entries) <= min(exits)`` and that interval overlaps (0, 1). Vertical planes (rectangles between two
floor points a, b and heights z0..z1) are cut with the segment via the signed distance to the plane.
Everything is vectorised over points x occluders.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from occpos.simulate.scene import Occluder

_EPS = 1e-9  # a keypoint exactly on an occluder face is visible (t = 1 is not "between")


def segment_hits_boxes(center: np.ndarray, points: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(3,) camera centre, (N, 3) points, (B, 3) box minima, (B, 3) maxima -> (N, B) bool: segment blocked."""
    d = points[:, None, :] - center[None, None, :]                  # (N, 1, 3)
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (lo[None, :, :] - center) / d                          # (N, B, 3)
        t2 = (hi[None, :, :] - center) / d
    tnear = np.minimum(t1, t2)
    tfar = np.maximum(t1, t2)
    # axis with d == 0: inside the slab -> no constraint; outside -> never hit
    par = d == 0
    inside = (center >= lo) & (center <= hi)                          # (B, 3)
    tnear = np.where(par, np.where(inside[None], -np.inf, np.inf), tnear)
    tfar = np.where(par, np.where(inside[None], np.inf, -np.inf), tfar)
    t_in = tnear.max(axis=2)
    t_out = tfar.min(axis=2)
    return (t_in <= t_out) & (t_in < 1.0 - _EPS) & (t_out > _EPS)


def segment_hits_planes(center: np.ndarray, points: np.ndarray, a: np.ndarray, b: np.ndarray,
                        z: np.ndarray) -> np.ndarray:
    """(3,) centre, (N, 3) points, (Q, 2) a, (Q, 2) b, (Q, 2) [z0, z1] -> (N, Q) bool: segment blocked."""
    ab = b - a                                                        # (Q, 2)
    n = np.stack([-ab[:, 1], ab[:, 0]], axis=1)                       # (Q, 2) horizontal normal
    sc = np.sum(n * (center[None, :2] - a), axis=1)                   # (Q,) signed distance of the camera
    sx = (points[:, None, :2] - a[None]) * n[None]                    # (N, Q, 2)
    sx = sx.sum(axis=2)                                               # (N, Q)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = sc[None, :] / (sc[None, :] - sx)                          # (N, Q) crossing parameter
    cross = (sc[None, :] * sx < 0) & (t > _EPS) & (t < 1.0 - _EPS)
    p = center[None, None, :] + t[..., None] * (points[:, None, :] - center[None, None, :])  # (N, Q, 3)
    along = np.sum((p[..., :2] - a[None]) * ab[None], axis=2) / np.sum(ab * ab, axis=1)[None]
    within = (along >= 0) & (along <= 1) & (p[..., 2] >= z[None, :, 0]) & (p[..., 2] <= z[None, :, 1])
    return cross & within


def occluded(center: np.ndarray, points: np.ndarray, occluders: Sequence[Occluder]) -> np.ndarray:
    """(3,) camera centre, (..., 3) world points -> (...,) bool: hidden by any occluder."""
    pts = np.asarray(points, float)
    shape = pts.shape[:-1]
    flat = pts.reshape(-1, 3)
    hidden = np.zeros(flat.shape[0], bool)
    boxes = [o for o in occluders if o.kind == "box"]
    planes = [o for o in occluders if o.kind == "plane"]
    finite = np.isfinite(flat).all(axis=1)
    if boxes and finite.any():
        lo = np.stack([o.lo for o in boxes])
        hi = np.stack([o.hi for o in boxes])
        hidden[finite] |= segment_hits_boxes(center, flat[finite], lo, hi).any(axis=1)
    if planes and finite.any():
        a = np.stack([o.a for o in planes])
        b = np.stack([o.b for o in planes])
        z = np.array([o.z for o in planes])
        hidden[finite] |= segment_hits_planes(center, flat[finite], a, b, z).any(axis=1)
    return hidden.reshape(shape)
