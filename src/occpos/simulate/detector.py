"""The simulated 2D pose detector: what a YOLO-pose-like model reports for the projected true keypoints.

Scene key ``detector`` (all optional; defaults below)::

    detector:
      pixel_sigma: 0.015     # keypoint pixel noise std as a fraction of the person's pixel height, for a hip;
                             #   other keypoints scale with the COCO OKS per-keypoint sigmas (type_scale)
      type_scale: [...]      # 17 multipliers of pixel_sigma (default: COCO OKS sigma_k / sigma_hip)
      conf_mean: 0.85        # mean confidence of a visible keypoint (thesis Table 5.2: visible ones 0.5-0.8)
      conf_sigma: 0.08       # its std; clipped to [conf_min, 1]
      conf_min: 0.3          # lowest confidence of a real (visible) keypoint
      back_conf_factor: 0.6  # confidence factor for face keypoints of a person facing away from the camera
      miss_keypoint: 0.02    # probability that a visible keypoint is not reported
      miss_person: 0.01      # probability that a person is not detected in a frame
      min_visible: 3         # a person with fewer visible keypoints is not detected
      false_positives: 0.0   # mean number of ghost people per camera frame (Poisson)
      invented_ankle: 0.0    # probability per frame that an occluded ankle is "invented" at the occluder edge
      invented_conf: [0.15, 0.35]   # confidence range of invented ankles (thesis Table 5.2: 0.22 and 0.31)
      frame_drop: 0.0        # probability that a camera frame is missing from the output
      time_jitter: 0.0       # s, std of the timestamp noise per camera frame
      convention: yolo       # where the pose model puts each keypoint relative to the anatomical point
                             #   (CONVENTIONS: yolo, openpose, anatomical = none); m, scaled by height / 1.75 m

With ``pixel_sigma: 0`` and every probability 0 the output keypoints are exactly ``Camera.project`` of the points
the detector reports (``SimResult.reported``: the anatomical keypoints plus the convention's offset and the
person's slow bias; confidence ``conf_mean``), which the tests check; with ``convention: anatomical`` and
``population.bias_sigma: 0`` those are the anatomical keypoints themselves.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from occpos.errors import InputError

# COCO keypoint OKS sigmas (cocodataset.org keypoint evaluation; Ronchi & Perona 2017): per-type annotation spread.
COCO_SIGMAS = np.array([0.026, 0.025, 0.025, 0.035, 0.035, 0.079, 0.079, 0.072, 0.072, 0.062, 0.062,
                        0.107, 0.107, 0.087, 0.087, 0.089, 0.089])
DEFAULT_TYPE_SCALE = COCO_SIGMAS / COCO_SIGMAS[11]  # relative to a hip

# Detector conventions: where a pose model trained on a data set's annotations puts each COCO-17 keypoint relative
# to the anatomical point of occpos.simulate.anthropometry, (17, 3) [forward, outward, up] m for a 1.75 m adult
# ("outward": to the person's left for left keypoints, right for right ones). Magnitudes: Needham et al. 2021 (Sci.
# Rep. 11:20673) found OpenPose / AlphaPose / DeepLabCut joint centres systematically off the marker-based ones by
# ~30-50 mm at the hip and knee and 1-15 mm at the ankle ("most likely due to mislabelling of ground truth data in
# the training datasets"). Directions are assumptions from how COCO annotators click the visible surface: the hip
# at the side of the pelvis (above and outside the joint centre), the shoulder at the top of the shoulder (above
# and outside the glenohumeral joint), the knee at the front of the knee. Face keypoints are surface points already.
_Z = [0.0, 0.0, 0.0]
CONVENTIONS = {
    "anatomical": np.zeros((17, 3)),
    "yolo": np.array([_Z] * 5 + [[0.0, 0.02, 0.03]] * 2 + [_Z] * 4 + [[0.0, 0.03, 0.04]] * 2
                     + [[0.02, 0.0, 0.01]] * 2 + [[0.0, 0.0, 0.01]] * 2),
    "openpose": np.array([_Z] * 5 + [[0.0, 0.02, 0.02]] * 2 + [_Z] * 4 + [[0.0, 0.02, 0.05]] * 2
                         + [[0.01, 0.0, 0.03]] * 2 + [[0.01, 0.0, 0.005]] * 2),
}


@dataclass
class DetectorModel:
    pixel_sigma: float = 0.015
    type_scale: list | None = None
    conf_mean: float = 0.85
    conf_sigma: float = 0.08
    conf_min: float = 0.3
    back_conf_factor: float = 0.6
    miss_keypoint: float = 0.02
    miss_person: float = 0.01
    min_visible: int = 3
    false_positives: float = 0.0
    invented_ankle: float = 0.0
    invented_conf: list | None = None
    frame_drop: float = 0.0
    time_jitter: float = 0.0
    convention: str = "yolo"

    @property
    def offsets(self) -> np.ndarray:
        """(17, 3) [forward, outward, up] m of the convention, for a 1.75 m adult."""
        return CONVENTIONS[self.convention]

    @property
    def model_name(self) -> str:
        """The ``model`` the simulated keypoints JSONL records ('occpos-simulate-<convention>'), so that
        :func:`occpos.estimate.body.default_convention` picks the default body of the convention simulated ('yolo'
        for ``yolo``, whose name contains it; 'coco' for ``openpose`` and ``anatomical``), as it does for the
        bundled pose model's own output."""
        return f"occpos-simulate-{self.convention}"

    @property
    def scale(self) -> np.ndarray:
        """(17,) per-keypoint noise multipliers."""
        return DEFAULT_TYPE_SCALE if self.type_scale is None else np.asarray(self.type_scale, float)

    @property
    def invented_range(self) -> tuple[float, float]:
        r = self.invented_conf if self.invented_conf is not None else [0.15, 0.35]
        return float(r[0]), float(r[1])

    @classmethod
    def from_dict(cls, d: dict, where: str = "detector") -> DetectorModel:
        """Validated model; unknown keys and out-of-range values raise :class:`InputError` naming the key."""
        if not isinstance(d, dict):
            raise InputError(f"{where}: expected a mapping")
        names = {f.name for f in fields(cls)}
        unknown = set(map(str, d)) - names
        if unknown:
            raise InputError(f"{where}: unknown key(s) {', '.join(sorted(unknown))} "
                             f"(expected some of {', '.join(sorted(names))})")
        probs = {"miss_keypoint", "miss_person", "invented_ankle", "frame_drop", "back_conf_factor"}
        out = cls()
        for k, v in d.items():
            w = f"{where}.{k}"
            if k == "convention":
                if v not in CONVENTIONS:
                    raise InputError(f"{w}: expected one of {', '.join(CONVENTIONS)}, got {v!r}")
                out.convention = str(v)
                continue
            if k in ("type_scale", "invented_conf"):
                n = 17 if k == "type_scale" else 2
                if not isinstance(v, list) or len(v) != n or not all(
                        isinstance(x, (int, float)) and not isinstance(x, bool) and x >= 0 for x in v):
                    raise InputError(f"{w}: expected a list of {n} non-negative numbers, got {v!r}")
                if k == "invented_conf" and not (0 <= v[0] <= v[1] <= 1):
                    raise InputError(f"{w}: expected [low, high] within [0, 1], got {v!r}")
                setattr(out, k, [float(x) for x in v])
                continue
            if k == "min_visible":
                if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                    raise InputError(f"{w}: expected a positive integer, got {v!r}")
                out.min_visible = v
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or v < 0:
                raise InputError(f"{w}: expected a non-negative number, got {v!r}")
            if (k in probs or k.startswith("conf")) and v > 1:
                raise InputError(f"{w}: expected a value in [0, 1], got {v!r}")
            setattr(out, k, float(v))
        return out
