"""The per-person, per-camera estimate record passed from the estimator to the tracker and to fusion."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class PersonEstimate:
    """Floor position of one detected person in one camera frame.

    Attributes:
        xy: (2,) floor position in world metres.
        cov: (2, 2) covariance of ``xy`` in m^2.
        z: height of the feet above the floor in metres (0 unless elevation was estimated).
        z_sigma: standard deviation of ``z`` (m), NaN when not estimated.
        keypoints: (17, 3) (u, v, conf) pixels in the original image, COCO-17.
        score: detection score in [0, 1].
        n_used: number of cues that contributed to ``xy``: keypoints, plus 1 when the box-bottom cue was used
            (``extra["box_cue"] == "used"``, :mod:`occpos.estimate.estimator`).
        height: person height used (m); ``height_known`` tells whether it was measured or the default.
        method: estimator that produced the record ('wmean', 'lsq', 'box', 'ankles', ...).
        camera: camera name; frame, time: frame index and capture time (s).
        floor_points: (17, 2) per-keypoint floor points after bias correction (NaN where unused).
        bbox: (4,) [x1, y1, x2, y2] pixels or None.
    """

    xy: np.ndarray
    cov: np.ndarray
    keypoints: np.ndarray
    z: float = 0.0
    z_sigma: float = float("nan")
    score: float = 1.0
    n_used: int = 0
    height: float = float("nan")
    height_known: bool = False
    method: str = "wmean"
    camera: str = ""
    frame: int = 0
    time: float = 0.0
    floor_points: np.ndarray | None = None
    bbox: np.ndarray | None = None
    extra: dict = field(default_factory=dict)
