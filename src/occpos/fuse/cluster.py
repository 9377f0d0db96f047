"""Group the estimates of one time window that belong to the same person (one group per person).

Hierarchical clustering (SciPy, complete linkage) on a covariance-aware distance: the Mahalanobis distance of
the difference of two floor positions under the sum of their covariances,
``d_ij = sqrt((x_i - x_j)^T (C_i + C_j)^-1 (x_i - x_j))``. Two estimates of the same camera are two people, and
estimates farther apart than ``max_distance`` metres are never one person: both get a large FINITE distance
(SciPy rejects infinities; GUIDE section 2), and with complete linkage a cluster containing such a pair is
never formed as long as the cut (``cluster_distance``) lies below it. People seen by one camera stay singletons.
"""

from __future__ import annotations

import numpy as np

from occpos.estimate.records import PersonEstimate

FORBIDDEN = 1.0e6  # distance of pairs that must not merge: finite for SciPy, far above any sensible cut
_CAP = 1.0e5       # cap of ordinary distances (near-singular covariances) below FORBIDDEN


def distance_matrix(xy: np.ndarray, cov: np.ndarray, cameras: np.ndarray, max_distance: float) -> np.ndarray:
    """(N, 2) metres, (N, 2, 2) m^2, (N,) camera ids -> (N, N) symmetric distances (zero diagonal)."""
    d = xy[:, None, :] - xy[None, :, :]                     # (N, N, 2)
    s = cov[:, None, :, :] + cov[None, :, :, :]             # (N, N, 2, 2)
    a, b, c = s[..., 0, 0], s[..., 0, 1], s[..., 1, 1]
    det = a * c - b * b
    with np.errstate(divide="ignore", invalid="ignore"):
        # d^T S^-1 d with the closed-form 2x2 inverse [c -b; -b a] / det
        m2 = (c * d[..., 0] ** 2 - 2 * b * d[..., 0] * d[..., 1] + a * d[..., 1] ** 2) / det
    dist = np.sqrt(np.clip(np.nan_to_num(m2, nan=_CAP ** 2, posinf=_CAP ** 2), 0.0, _CAP ** 2))
    euclid = np.hypot(d[..., 0], d[..., 1])
    forbid = (cameras[:, None] == cameras[None, :]) | (euclid > max_distance) | ~(det > 0)
    dist = np.where(forbid, FORBIDDEN, dist)
    np.fill_diagonal(dist, 0.0)
    return dist


def cluster_estimates(estimates: list[PersonEstimate], cluster_distance: float = 3.0,
                      max_distance: float = 1.0) -> list[list[int]]:
    """Indices of ``estimates`` grouped per person; groups ordered by their first index.

    ``cluster_distance`` is the cut on the complete-linkage distance (dimensionless, ~sigma units); it must be
    below :data:`FORBIDDEN`.
    """
    n = len(estimates)
    if n == 0:
        return []
    if n == 1:
        return [[0]]
    if not 0 < cluster_distance < FORBIDDEN:
        raise ValueError(f"cluster_distance must lie in (0, {FORBIDDEN:g})")
    from scipy.cluster.hierarchy import fcluster, linkage
    from scipy.spatial.distance import squareform

    xy = np.array([e.xy for e in estimates], dtype=np.float64).reshape(n, 2)
    cov = np.array([e.cov for e in estimates], dtype=np.float64).reshape(n, 2, 2)
    cams = np.array([e.camera for e in estimates])
    dist = distance_matrix(xy, cov, cams, max_distance)
    z = linkage(squareform(dist, checks=False), method="complete")
    labels = fcluster(z, t=cluster_distance, criterion="distance")
    groups: dict[int, list[int]] = {}
    for i, lab in enumerate(labels):
        groups.setdefault(int(lab), []).append(i)
    return sorted(groups.values(), key=lambda g: g[0])
