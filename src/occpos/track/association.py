"""Costs and gated Hungarian assignment between predicted tracks and new detections.

Two cues, both vectorised over all (track, detection) pairs:

- floor: the squared Mahalanobis distance of a detection's position to a track's predicted position under the
  innovation covariance ``S = H P H^T + R`` (track prediction uncertainty plus the detection's own covariance);
- image: 1 - OKS (COCO object keypoint similarity) between the detection's keypoints and the track's last
  keypoints, which separates two people who stand close on the floor but look different in the image.

The combined cost is ``d2 / gate^2 + w_img * (1 - OKS)``; pairs outside the chi gate or the metric gate are
forbidden and never assigned.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

from occpos.pose.boxes import box_iou

# COCO-17 per-keypoint OKS constants sigma_i (COCO keypoint evaluation, cocodataset.org/#keypoints-eval)
OKS_SIGMAS = np.array([0.26, 0.25, 0.25, 0.35, 0.35, 0.79, 0.79, 0.72, 0.72, 0.62, 0.62,
                       1.07, 1.07, 0.87, 0.87, 0.89, 0.89]) / 10.0
_MIN_CONF = 0.05  # keypoints below this confidence are "not detected" for OKS (keypoints JSONL: 0 = missing)
_FORBIDDEN = 1e6  # finite stand-in for a forbidden pair (linear_sum_assignment rejects infinite rows)


def mahalanobis2(pred_xy: np.ndarray, pred_cov: np.ndarray, meas_xy: np.ndarray,
                 meas_cov: np.ndarray) -> np.ndarray:
    """Squared Mahalanobis distances.

    (T, 2) predicted positions m, (T, 2, 2) their covariances, (D, 2) detections m, (D, 2, 2) their
    covariances -> (T, D) ``y^T S^-1 y`` with ``y = z - x`` and ``S = P_pos + R``.
    """
    T, D = len(pred_xy), len(meas_xy)
    if T == 0 or D == 0:
        return np.zeros((T, D))
    y0 = meas_xy[None, :, 0] - pred_xy[:, None, 0]                 # (T, D)
    y1 = meas_xy[None, :, 1] - pred_xy[:, None, 1]
    a = pred_cov[:, None, 0, 0] + meas_cov[None, :, 0, 0]          # S = [[a, b], [c, d]], (T, D) each
    b = pred_cov[:, None, 0, 1] + meas_cov[None, :, 0, 1]
    c = pred_cov[:, None, 1, 0] + meas_cov[None, :, 1, 0]
    d = pred_cov[:, None, 1, 1] + meas_cov[None, :, 1, 1]
    # y^T S^-1 y with the closed-form inverse S^-1 = [[d, -b], [-c, a]] / det
    return (d * y0 * y0 - (b + c) * y0 * y1 + a * y1 * y1) / (a * d - b * c)


def weak_detections(cov: np.ndarray, sigma: float) -> np.ndarray:
    """(N, 2, 2) m^2 covariances -> (N,) bool: the major-axis standard deviation exceeds ``sigma`` m (an estimate
    along a long viewing ray, not localised along it); ``sigma`` <= 0: none is weak."""
    if sigma <= 0 or len(cov) == 0:
        return np.zeros(len(cov), bool)
    a, b, c = cov[:, 0, 0], cov[:, 0, 1], cov[:, 1, 1]
    major = 0.5 * (a + c) + np.sqrt(0.25 * (a - c) ** 2 + b * b)                  # largest eigenvalue, m^2
    return major > sigma ** 2


def oks(track_kps: np.ndarray, det_kps: np.ndarray) -> np.ndarray:
    """(T, 17, 3) and (D, 17, 3) keypoints (u, v, conf) pixels -> (T, D) OKS in [0, 1].

    OKS = mean over keypoints seen in both of exp(-d^2 / (2 s^2 k_i^2)), with the object scale ``s^2`` the area
    of the track keypoints' bounding box (COCO uses the segment area; the box is the usual stand-in). Pairs
    with no common keypoint get 0.5 (no information either way).
    """
    T, D = len(track_kps), len(det_kps)
    if T == 0 or D == 0:
        return np.zeros((T, D))
    tv = track_kps[:, :, 2] >= _MIN_CONF                            # (T, 17)
    dv = det_kps[:, :, 2] >= _MIN_CONF                              # (D, 17)
    hi = np.max(np.where(tv[..., None], track_kps[:, :, :2], -np.inf), axis=1)  # (T, 2)
    lo = np.min(np.where(tv[..., None], track_kps[:, :, :2], np.inf), axis=1)
    span = np.where(np.isfinite(hi) & np.isfinite(lo), hi - lo, 0.0)
    area = np.maximum(span[:, 0] * span[:, 1], 1.0)                 # px^2, avoid /0 for a single keypoint
    d2 = np.sum((track_kps[:, None, :, :2] - det_kps[None, :, :, :2]) ** 2, axis=-1)  # (T, D, 17)
    e = np.exp(-d2 / (2.0 * area[:, None, None] * OKS_SIGMAS ** 2))
    both = tv[:, None, :] & dv[None, :, :]
    n = both.sum(axis=-1)
    out = np.where(n > 0, (e * both).sum(axis=-1) / np.maximum(n, 1), 0.5)
    return out


def keypoint_boxes(kps: np.ndarray) -> np.ndarray:
    """(N, 17, 3) keypoints -> (N, 4) boxes [x0, y0, x1, y1] px of the detected keypoints (NaN when none)."""
    v = kps[:, :, 2] >= _MIN_CONF
    lo = np.min(np.where(v[..., None], kps[:, :, :2], np.inf), axis=1)
    hi = np.max(np.where(v[..., None], kps[:, :, :2], -np.inf), axis=1)
    box = np.c_[lo, hi]
    box[~v.any(axis=1)] = np.nan
    return box


def keypoint_box_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(T, 17, 3) and (D, 17, 3) keypoints -> (T, D) IoU of their keypoint boxes (0 where undefined)."""
    with np.errstate(invalid="ignore"):
        iou = box_iou(keypoint_boxes(a), keypoint_boxes(b))  # NaN rows: no visible keypoint
    return np.nan_to_num(iou, nan=0.0)


def gated_cost(d2: np.ndarray, dist: np.ndarray, img_cost: np.ndarray | None, gate_chi: float,
               gate_metres: float, image_weight: float) -> tuple[np.ndarray, np.ndarray]:
    """Combine the cues: (T, D) squared Mahalanobis, (T, D) Euclidean m, optional (T, D) image cost in [0, 1]
    -> ((T, D) cost, (T, D) bool allowed)."""
    allowed = (d2 <= gate_chi ** 2) & (dist <= gate_metres)
    cost = d2 / gate_chi ** 2
    if img_cost is not None and image_weight > 0:
        cost = cost + image_weight * img_cost
    return np.where(allowed, cost, _FORBIDDEN), allowed


def assign(cost: np.ndarray, allowed: np.ndarray) -> list[tuple[int, int]]:
    """Hungarian assignment (scipy ``linear_sum_assignment``) keeping only allowed pairs.

    (T, D) cost, (T, D) allowed -> list of (track index, detection index).
    """
    if cost.size == 0 or not allowed.any():
        return []
    rows, cols = linear_sum_assignment(cost)
    return [(int(r), int(c)) for r, c in zip(rows, cols, strict=True) if allowed[r, c]]
