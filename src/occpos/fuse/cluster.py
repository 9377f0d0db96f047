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
    return _sparse_distances(xy, cov, cameras, max_distance)[0]


def _sparse_distances(xy: np.ndarray, cov: np.ndarray, cameras: np.ndarray,
                      max_distance: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The (N, N) distance matrix, computed only for the mergeable pairs (other camera, within
    ``max_distance``; at 10 cameras x 10 people about a tenth of all pairs), the rest :data:`FORBIDDEN`.
    Also returns those pairs (i < j) and their distances: (N, N), (P,), (P,), (P,)."""
    from scipy.spatial import cKDTree

    n = len(xy)
    # candidate pairs within max_distance from a k-d tree (at 100 estimates 3x cheaper than the dense test)
    finite = bool(np.isfinite(xy).all())
    pts = xy if finite else np.nan_to_num(xy, nan=1e12, posinf=1e12, neginf=-1e12)
    ij = cKDTree(pts).query_pairs(max_distance, output_type="ndarray") if n > 1 else np.zeros((0, 2), int)
    if not finite:  # non-finite positions never merge
        ij = ij[np.isfinite(xy[ij]).all(axis=(1, 2))]
    i, j = ij[:, 0], ij[:, 1]
    other = cameras[i] != cameras[j]
    i, j = i[other], j[other]                                # (P,) candidate pairs, i < j
    dx, dy = (xy[i] - xy[j]).T
    c3 = cov.reshape(n, 4)[:, [0, 1, 3]]                     # (N, 3) distinct entries cxx, cxy, cyy
    a, b, c = (c3[i] + c3[j]).T                              # summed covariance S = [[a, b], [b, c]]
    det = a * c - b * b
    num = (c * dx - 2.0 * b * dy) * dx + a * dy * dy         # d^T adj(S) d; d^T S^-1 d = num / det
    ok = det > 0
    if ok.all():
        d = np.sqrt(np.clip(num / det, 0.0, _CAP ** 2))
    else:
        d = np.sqrt(np.clip(num / np.where(ok, det, 1.0), 0.0, _CAP ** 2))
        d[~ok] = FORBIDDEN
    dist = np.full((n, n), FORBIDDEN)
    dist[i, j] = d
    dist[j, i] = d
    np.fill_diagonal(dist, 0.0)
    return dist, i, j, d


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
                   max_distance: float, pairs: list | None = None) -> tuple[list[list[int]], np.ndarray]:
    """:func:`cluster_estimates` on arrays ((N, 2), (N, 2, 2), (N,) int camera codes); also returns the
    (N, N) distance matrix. ``pairs``: a list that receives the (i, j, d) arrays of the finite pairs (i < j)."""
    n = len(xy)
    dist, pi, pj, pd = _sparse_distances(xy, cov, cams, max_distance)
    if pairs is not None:
        pairs[:] = [pi, pj, pd]
    if n == 1:
        return [[0]], dist
    # people far apart never merge: cluster each connected component of "may merge" pairs on its own
    # (complete linkage never joins two components; components are usually one person each)
    edge = pd <= cluster_distance
    ei, ej = pi[edge], pj[edge]
    comp = _edge_components(n, ei, ej)                       # label = smallest member index
    order = np.argsort(comp, kind="stable")
    sc = comp[order]
    bounds = np.concatenate(([0], np.flatnonzero(sc[1:] != sc[:-1]) + 1, [n]))  # component k: bounds[k:k+2]
    start, size = bounds[:-1], np.diff(bounds)
    # a component whose every pair is an edge (within the cut) ends as one cluster under complete linkage
    edges = np.bincount(comp[ei], minlength=n)[sc[start]]
    simple = edges == size * (size - 1) // 2
    ol, bl = order.tolist(), bounds.tolist()
    groups: list[list[int]] = [ol[bl[k]:bl[k + 1]] for k in np.flatnonzero(simple).tolist()]
    hard = np.flatnonzero(~simple)
    if hard.size:
        from scipy.cluster.hierarchy import fcluster, linkage
        from scipy.spatial.distance import squareform

        for k in hard:
            idx = order[bounds[k]:bounds[k + 1]]
            sub = dist[np.ix_(idx, idx)]
            labels = fcluster(linkage(squareform(sub, checks=False), method="complete"), t=cluster_distance,
                              criterion="distance")
            for lab in np.unique(labels):
                groups.append(idx[labels == lab].tolist())
    groups.sort(key=lambda g: g[0])
    return groups, dist


def _edge_components(n: int, i: np.ndarray, j: np.ndarray) -> np.ndarray:
    """Connected-component labels (smallest member index) of N nodes with undirected edges (i, j), by
    min-label propagation over the edge list with pointer jumping (a few vectorised passes)."""
    labels = np.arange(n)
    if i.size == 0:
        return labels
    while True:
        new = labels.copy()
        np.minimum.at(new, i, labels[j])
        np.minimum.at(new, j, labels[i])
        new = new[new]
        if np.array_equal(new, labels):
            return labels
        labels = new
