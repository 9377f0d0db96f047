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
    """(N, 2) metres, (N, 2, 2) m^2, (N,) camera ids (ints are fastest) -> (N, N) symmetric distances."""
    dx = xy[:, 0, None] - xy[None, :, 0]                    # (N, N)
    dy = xy[:, 1, None] - xy[None, :, 1]
    a = cov[:, 0, 0, None] + cov[None, :, 0, 0]             # summed covariance S = [[a, b], [b, c]]
    b = cov[:, 0, 1, None] + cov[None, :, 0, 1]
    c = cov[:, 1, 1, None] + cov[None, :, 1, 1]
    det = a * c - b * b
    num = c * dx * dx - 2.0 * b * dx * dy + a * dy * dy      # d^T adj(S) d; d^T S^-1 d = num / det
    ok = det > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        m2 = np.where(ok, num / np.where(ok, det, 1.0), _CAP ** 2)
    dist = np.sqrt(np.clip(m2, 0.0, _CAP ** 2))
    forbid = (cameras[:, None] == cameras[None, :]) | (dx * dx + dy * dy > max_distance * max_distance) | ~ok
    dist[forbid] = FORBIDDEN
    np.fill_diagonal(dist, 0.0)
    return dist


def components(adj: np.ndarray) -> np.ndarray:
    """(N, N) symmetric bool adjacency -> (N,) connected-component labels (smallest member index), by min-label
    propagation (a few vectorised passes; SciPy's csgraph costs more in input validation at these sizes)."""
    n = adj.shape[0]
    labels = np.arange(n)
    big = np.full((n, n), n)
    while True:
        new = np.minimum(labels, np.where(adj, labels[None, :], big).min(axis=1))
        new = new[new]  # pointer jumping: follow labels to their own label
        if np.array_equal(new, labels):
            return labels
        labels = new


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
    xy = np.array([e.xy for e in estimates], dtype=np.float64).reshape(n, 2)
    cov = np.array([e.cov for e in estimates], dtype=np.float64).reshape(n, 2, 2)
    codes: dict[str, int] = {}
    cams = np.array([codes.setdefault(e.camera, len(codes)) for e in estimates])
    return cluster_arrays(xy, cov, cams, cluster_distance, max_distance)[0]


def cluster_arrays(xy: np.ndarray, cov: np.ndarray, cams: np.ndarray, cluster_distance: float,
                   max_distance: float) -> tuple[list[list[int]], np.ndarray]:
    """:func:`cluster_estimates` on arrays ((N, 2), (N, 2, 2), (N,) int camera codes); also returns the
    (N, N) distance matrix."""
    from scipy.cluster.hierarchy import fcluster, linkage
    from scipy.spatial.distance import squareform

    n = len(xy)
    dist = distance_matrix(xy, cov, cams, max_distance)
    if n == 1:
        return [[0]], dist
    # people far apart never merge: cluster each connected component of "may merge" pairs on its own
    # (complete linkage never joins two components; components are usually one person each)
    comp = components(dist <= cluster_distance)
    # per component: its largest pairwise distance (vectorised); components within the cut are one cluster
    rowmax = np.where(comp[:, None] == comp[None, :], dist, 0.0).max(axis=1)
    order = np.argsort(comp, kind="stable")
    _, start = np.unique(comp[order], return_index=True)
    compmax = np.maximum.reduceat(rowmax[order], start)
    bounds = np.r_[start, n]
    groups: list[list[int]] = []
    for k in range(len(start)):
        idx = order[bounds[k]:bounds[k + 1]]
        if compmax[k] <= cluster_distance:  # every pair mergeable: complete linkage ends with one cluster
            groups.append(idx.tolist())
            continue
        sub = dist[np.ix_(idx, idx)]
        labels = fcluster(linkage(squareform(sub, checks=False), method="complete"), t=cluster_distance,
                          criterion="distance")
        for lab in np.unique(labels):
            groups.append(idx[labels == lab].tolist())
    groups.sort(key=lambda g: g[0])
    return groups, dist
