"""A test that fails when sigma is 1.5x too small or too large (issue 12 item 4) on a simulated scene.

The band is the issue's "done when" for simulated scenes: the share of truths inside the reported 95 % ellipse in
[0.90, 0.98] and the median NEES in [0.7, 2.5]. A covariance 1.5x too small in sigma (S / 2.25) or too large
(S x 2.25) must fall outside it: shown on errors drawn from the covariances themselves (an ideal estimator) and
on the real pipeline's rows (`occpos simulate` -> `occpos track` -> the positions' cov_xx, cov_xy, cov_yy).
"""

from __future__ import annotations

import numpy as np
import pytest

from occpos.cli import main
from occpos.evaluate.io import COV_KEYS, read_positions_csv, read_truth_csv
from occpos.evaluate.trajectory import coverage, evaluate_trajectory
from testkit import REPO

INSIDE_BAND = (0.90, 0.98)     # issue 12, done when: simulated scenes
NEES_BAND = (0.7, 2.5)
SIGMA_FACTOR = 1.5             # the error the test must catch, in sigma
SCENE, CAMERA, FRAMES = REPO / "scenes" / "low_cameras.yaml", "cam2m5", 150   # the 2.5 m camera, 15 s


def in_band(res: dict) -> bool:
    return (res["coverage95"] is not None and INSIDE_BAND[0] <= res["coverage95"] <= INSIDE_BAND[1]
            and NEES_BAND[0] <= res["median_nees"] <= NEES_BAND[1])


def scaled(pos: dict, k: float) -> dict:
    """The same rows with every covariance multiplied by ``k``."""
    return {**pos, **{c: pos[c] * k for c in COV_KEYS}}


def test_band_accepts_an_honest_covariance_and_rejects_a_scaled_one():
    """An ideal estimator: each error drawn from its own (anisotropic, varied) reported covariance."""
    rng = np.random.default_rng(0)
    n = 4000
    sig = rng.uniform(0.02, 0.3, (n, 2))                                     # m
    ang = rng.uniform(0.0, np.pi, n)
    c, s = np.cos(ang), np.sin(ang)
    R = np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)         # (n, 2, 2)
    S = R @ (sig[:, :, None] ** 2 * np.eye(2)) @ np.swapaxes(R, 1, 2)
    e = np.einsum("nij,nj->ni", np.linalg.cholesky(S), rng.standard_normal((n, 2)))
    est = {"cov_xx": S[:, 0, 0], "cov_xy": S[:, 0, 1], "cov_yy": S[:, 1, 1]}
    rows = np.arange(n)
    assert in_band(coverage(est, rows, e[:, 0], e[:, 1]))
    for k in (SIGMA_FACTOR ** -2, SIGMA_FACTOR ** 2):
        assert not in_band(coverage(scaled(est, k), rows, e[:, 0], e[:, 1])), k


@pytest.fixture(scope="module")
def pipeline(tmp_path_factory) -> tuple[dict, dict]:
    """Positions (with covariances) of the real pipeline on the simulated scene, and its truth."""
    tmp = tmp_path_factory.mktemp("honesty")
    assert main(["simulate", str(SCENE), "-o", str(tmp / "sim"), "--frames", str(FRAMES)]) == 0
    assert main(["track", "-c", str(tmp / "sim" / f"{CAMERA}.yaml"), "-k", str(tmp / "sim" / f"{CAMERA}.jsonl"),
                 "-o", str(tmp / "trk"), "--no-video", "--no-map", "-q"]) == 0
    return read_positions_csv(tmp / "trk" / "positions.csv"), read_truth_csv(tmp / "sim" / "truth.csv")


# Measured on this scene: at 2744a50 (before the geometry-aware covariance and the slow/fast split of issue 12) inside
# 0.674, median NEES 4.39 over 482 matches (mean error 0.165 m): sigma ~2.1x too small. Now: inside 0.950, median
# NEES 1.19, mean error 0.066 m; with sigma / 1.5: 0.743, 2.69; with sigma x 1.5: 0.994, 0.53 (both outside).
# With the yolo body the simulated keypoints now select (their JSONL names the detector convention) and the
# tracker's recovery pass: inside 0.938, median NEES 1.27, mean error 0.064 m, recall 0.984; sigma / 1.5: 0.714,
# 2.85; sigma x 1.5: 0.994, 0.56.


def test_pipeline_sigma_too_small_is_caught(pipeline):
    """The pipeline's rows with sigma 1.5x smaller than reported fall outside the band."""
    pos, gt = pipeline
    assert evaluate_trajectory(pos, gt)["cov_matches"] > 300
    assert not in_band(evaluate_trajectory(scaled(pos, SIGMA_FACTOR ** -2), gt))


def test_pipeline_band_resolves_a_1p5x_sigma_error(pipeline):
    """On the pipeline's own error distribution, with its covariance scaled by the one factor ``c`` that makes
    the median NEES ideal: sigma 1.5x too small or too large from there leaves the band."""
    pos, gt = pipeline
    c = evaluate_trajectory(pos, gt)["median_nees"] / (2.0 * np.log(2.0))
    for k in (SIGMA_FACTOR ** -2, SIGMA_FACTOR ** 2):
        assert not in_band(evaluate_trajectory(scaled(pos, c * k), gt)), (c, k)


def test_pipeline_sigma_too_large_is_caught(pipeline):
    """The pipeline's rows with sigma 1.5x larger than reported fall outside the band."""
    pos, gt = pipeline
    assert not in_band(evaluate_trajectory(scaled(pos, SIGMA_FACTOR ** 2), gt))


def test_pipeline_covariance_is_honest(pipeline):
    r = evaluate_trajectory(*pipeline)
    assert in_band(r), (r["coverage95"], r["median_nees"])


# the documented figures of this scene (docs/protocol.md, "Low cameras"): mean error 0.064 m, recall 0.984
DOCUMENTED_ERROR, DOCUMENTED_RECALL = 0.064, 0.984


def test_pipeline_accuracy_does_not_regress(pipeline):
    """The fast accuracy regression check of issue 12 item 6: the short simulated low-camera scene must not get
    worse than its documented figures (tolerance: 15 % of the error, 1 point of recall)."""
    r = evaluate_trajectory(*pipeline)
    assert r["mean_error"] <= 1.15 * DOCUMENTED_ERROR and r["recall"] >= DOCUMENTED_RECALL - 0.01, \
        (r["mean_error"], r["recall"])
