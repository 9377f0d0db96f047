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


def _active(occ: Occluder, times: np.ndarray | None, n: int) -> np.ndarray:
    """(n,) bool: occluder present at each point's time (always when it has no windows or times is None)."""
    wins = occ.windows if occ.windows is not None else (None if occ.active is None else [occ.active])
    if wins is None or times is None:
        return np.ones(n, bool)
    act = np.zeros(n, bool)
    for t0, t1 in wins:
        act |= (times >= t0) & (times <= t1)
    return act


def occluded(center: np.ndarray, points: np.ndarray, occluders: Sequence[Occluder],
             times: np.ndarray | None = None) -> np.ndarray:
    """(3,) camera centre, (..., 3) world points [, (...,) times s] -> (...,) bool: hidden by an occluder.

    Occluders with presence windows (``active`` / ``during_visit``) only hide points whose time lies inside.
    """
    pts = np.asarray(points, float)
    shape = pts.shape[:-1]
    flat = pts.reshape(-1, 3)
    tflat = None if times is None else np.broadcast_to(np.asarray(times, float), shape).reshape(-1)
    hidden = np.zeros(flat.shape[0], bool)
    finite = np.isfinite(flat).all(axis=1)
    if not finite.any() or not occluders:
        return hidden.reshape(shape)
    fp = flat[finite]
    tf = None if tflat is None else tflat[finite]
    boxes = [o for o in occluders if o.kind == "box"]
    planes = [o for o in occluders if o.kind == "plane"]
    hit = np.zeros(fp.shape[0], bool)
    if boxes:
        lo = np.stack([o.lo for o in boxes])
        hi = np.stack([o.hi for o in boxes])
        act = np.stack([_active(o, tf, fp.shape[0]) for o in boxes], axis=1)
        hit |= (segment_hits_boxes(center, fp, lo, hi) & act).any(axis=1)
    if planes:
        a = np.stack([o.a for o in planes])
        b = np.stack([o.b for o in planes])
        z = np.array([o.z for o in planes])
        act = np.stack([_active(o, tf, fp.shape[0]) for o in planes], axis=1)
        hit |= (segment_hits_planes(center, fp, a, b, z) & act).any(axis=1)
    hidden[finite] = hit
    return hidden.reshape(shape)
