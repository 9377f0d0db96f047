"""Synthetic people for the estimate tests: the body model standing at a known position, projected with noise."""

from __future__ import annotations

import numpy as np

from occpos.estimate.body import BodyModel
from occpos.pose.keypoints import Person


def synth_person(camera, body: BodyModel, xy, height: float, rng: np.random.Generator | None = None,
                 pixel_sigma: float = 0.0, posture: float = 0.0, conf: float = 0.9, z: float = 0.0,
                 hidden=(), heading: float = 0.0) -> Person:
    """A Person whose keypoints are ``body`` at ``xy`` (m), ``height`` (m), feet at ``z``; pixel noise
    ``pixel_sigma`` px per 100 px of person height; ``posture`` x body.sigmas horizontal scatter; ``hidden``
    keypoint indices get confidence 0; the person faces ``heading`` rad (the body model's offsets turn). Its box
    is centred on the bottom point ``xy + body.box_bias`` (+ ``posture`` x body.box_sigma scatter, + the same
    pixel noise), the box-bottom cue's model."""
    rng = rng if rng is not None else np.random.default_rng(0)
    off = rng.normal(size=(17, 2)) * body.sigmas[:, None] * posture if posture else None
    X = body.keypoints_3d(np.asarray(xy, float), height, z=z, offsets=off, heading=heading)
    uv = camera.project(X)
    foot = camera.project(np.array([[xy[0], xy[1], z], [xy[0], xy[1], z + height]]))
    h_px = float(np.linalg.norm(foot[1] - foot[0]))
    if pixel_sigma:
        uv = uv + rng.normal(size=uv.shape) * pixel_sigma * h_px / 100.0
    kp = np.c_[uv, np.full(17, conf)]
    kp[list(hidden), 2] = 0.0
    # the detector's box: centred on the person's vertical axis, bottom on the soles (noise drawn last: the
    # keypoints' random stream is the same with and without it)
    bxy = np.asarray(xy, float) + body.box_bias
    if posture:
        bxy = bxy + rng.normal(size=2) * body.box_sigma * posture
    bottom = camera.project(np.array([[bxy[0], bxy[1], z]]))[0]
    if pixel_sigma:
        bottom = bottom + rng.normal(size=2) * pixel_sigma * h_px / 100.0
    half = float(np.max(np.abs(uv[:, 0] - bottom[0]))) + 0.1 * h_px
    box = np.array([bottom[0] - half, foot[1, 1] - 0.05 * h_px, bottom[0] + half, bottom[1]])
    return Person(kp, score=0.9, bbox=box)
