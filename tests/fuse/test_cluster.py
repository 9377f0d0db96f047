"""Clustering: covariance-aware distance, same-camera pairs never merged, max_distance, singletons kept."""

from __future__ import annotations

import numpy as np
from fuse_helpers import make_estimate

from occpos.fuse.cluster import FORBIDDEN, cluster_estimates, distance_matrix


def test_two_people_three_cameras():
    rng = np.random.default_rng(0)
    people = [np.array([1.0, 1.0]), np.array([3.0, 1.2])]
    ests = []
    for cam in ("c1", "c2", "c3"):
        for xy in people:
            ests.append(make_estimate(xy + rng.normal(0, 0.05, 2), camera=cam, sigma=0.1))
    groups = cluster_estimates(ests, cluster_distance=3.0, max_distance=1.0)
    assert len(groups) == 2
    for g in groups:
        assert sorted(ests[i].camera for i in g) == ["c1", "c2", "c3"]
        centre = np.mean([ests[i].xy for i in g], axis=0)
        assert min(np.linalg.norm(centre - p) for p in people) < 0.1


def test_same_camera_never_merged_even_when_close():
    ests = [make_estimate([0.0, 0.0], camera="c1"), make_estimate([0.05, 0.0], camera="c1"),
            make_estimate([0.02, 0.0], camera="c2")]
    groups = cluster_estimates(ests)
    assert len(groups) == 2
    assert all(len({ests[i].camera for i in g}) == len(g) for g in groups)


def test_max_distance_and_singletons():
    # very uncertain estimates (sigma 2 m) 1.5 m apart: Mahalanobis small, but beyond max_distance
    ests = [make_estimate([0.0, 0.0], camera="c1", sigma=2.0), make_estimate([1.5, 0.0], camera="c2", sigma=2.0),
            make_estimate([10.0, 0.0], camera="c3")]
    assert cluster_estimates(ests, max_distance=1.0) == [[0], [1], [2]]
    assert cluster_estimates(ests, max_distance=2.0) == [[0, 1], [2]]
    assert cluster_estimates([]) == []
    assert cluster_estimates(ests[:1]) == [[0]]


def test_covariance_matters():
    # 0.4 m apart: far in sigma units for precise estimates, close for uncertain ones
    precise = [make_estimate([0.0, 0.0], camera="c1", sigma=0.05), make_estimate([0.4, 0.0], camera="c2", sigma=0.05)]
    loose = [make_estimate([0.0, 0.0], camera="c1", sigma=0.3), make_estimate([0.4, 0.0], camera="c2", sigma=0.3)]
    assert len(cluster_estimates(precise)) == 2
    assert len(cluster_estimates(loose)) == 1


def test_distance_matrix_is_finite_symmetric():
    xy = np.array([[0.0, 0.0], [0.3, 0.1], [5.0, 5.0]])
    cov = np.stack([np.eye(2) * 0.01, np.diag([0.04, 0.01]), np.zeros((2, 2))])  # last: singular
    d = distance_matrix(xy, cov, np.array(["a", "b", "a"]), 1.0)
    assert np.all(np.isfinite(d)) and np.allclose(d, d.T) and np.all(np.diag(d) == 0)
    expected = np.sqrt(0.3 ** 2 / 0.05 + 0.1 ** 2 / 0.02)
    assert np.isclose(d[0, 1], expected)
    assert d[0, 2] == FORBIDDEN and d[1, 2] == FORBIDDEN


def test_reattach_joins_an_orphan_blocked_by_one_poor_member():
    from occpos.fuse.engine import reattach_singletons

    # c1, c2, c4 agree; c3 is poor (big covariance, 1.6 m off) but within the cut of c1, c2 and beyond
    # max_distance of c4, so complete linkage leaves it alone although it agrees with the fused estimate
    ests = [make_estimate([0.0, 0.0], camera="c1", sigma=0.1), make_estimate([0.05, 0.0], camera="c2", sigma=0.1),
            make_estimate([1.6, 0.0], camera="c3", sigma=0.8), make_estimate([-0.1, 0.0], camera="c4", sigma=0.1)]
    groups = cluster_estimates(ests, cluster_distance=5.0, max_distance=1.65)
    assert groups == [[0, 1, 3], [2]]
    xy = np.array([e.xy for e in ests])
    cov = np.array([e.cov for e in ests])
    cams = np.arange(4)
    assert reattach_singletons(groups, xy, cov, cams, 5.0, 1.65) == [[0, 1, 2, 3]]
    # an orphan whose camera is already in the cluster is never joined
    assert reattach_singletons(groups, xy, cov, np.array([0, 1, 0, 3]), 5.0, 1.65) == groups


def test_sparse_clustering_equals_dense_complete_linkage():
    """The k-d tree pairs + per-component linkage give the flat clusters of one complete-linkage run over the
    dense matrix (every pair's Mahalanobis distance, FORBIDDEN for same-camera or far pairs)."""
    from scipy.cluster.hierarchy import fcluster, linkage
    from scipy.spatial.distance import squareform

    from occpos.fuse.cluster import cluster_arrays

    rng = np.random.default_rng(3)
    for _ in range(60):
        n = int(rng.integers(2, 40))
        xy = rng.uniform(0, 5, (n, 2))
        cov = np.tile(np.eye(2) * 0.03, (n, 1, 1)) * rng.uniform(0.5, 2.0, (n, 1, 1))
        cams = rng.integers(0, 6, n)
        groups, _ = cluster_arrays(xy, cov, cams, 3.0, 2.0)
        d = xy[:, None] - xy[None]
        s = cov[:, None] + cov[None]
        dense = np.sqrt(np.einsum("abi,abij,abj->ab", d, np.linalg.inv(s), d))
        dense[(cams[:, None] == cams[None]) | (np.linalg.norm(d, axis=-1) > 2.0)] = FORBIDDEN
        np.fill_diagonal(dense, 0.0)
        labels = fcluster(linkage(squareform(dense, checks=False), "complete"), t=3.0, criterion="distance")
        ref = sorted(sorted(np.flatnonzero(labels == k).tolist()) for k in np.unique(labels))
        assert sorted(sorted(g) for g in groups) == ref
