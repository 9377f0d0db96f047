"""Synthetic keypoints for track tests: walking bodies projected through a test camera into keypoints JSONL."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

# lateral half-widths (m) of the paired COCO-17 keypoints (ears, shoulders, elbows, wrists, hips, knees, ankles),
# rounded from Winter, "Biomechanics and Motor Control of Human Movement" (segment widths of a 1.75 m adult)
_HALF_WIDTH = np.array([0.0, 0.03, 0.03, 0.07, 0.07, 0.19, 0.19, 0.22, 0.22, 0.22, 0.22,
                        0.09, 0.09, 0.09, 0.09, 0.09, 0.09])
_SIDE = np.array([0, 1, -1, 1, -1, 1, -1, 1, -1, 1, -1, 1, -1, 1, -1, 1, -1])


def body_points(xy, heading: float, height: float, ratios: np.ndarray) -> np.ndarray:
    """(2,) floor position m, heading rad, height m, (17,) ratios -> (17, 3) world points."""
    left = np.array([-np.sin(heading), np.cos(heading)])
    lat = (_HALF_WIDTH * _SIDE)[:, None] * left
    return np.c_[np.asarray(xy, float) + lat, ratios * height]


def person_json(camera, xy, heading, height, ratios, rng, px_noise=0.5, hide_below: float | None = None,
                score=0.9) -> dict | None:
    pts = body_points(xy, heading, height, ratios)
    uv = camera.project(pts)
    conf = np.full(17, 0.9)
    if hide_below is not None:
        conf[pts[:, 2] < hide_below] = 0.0
    uv = uv + rng.normal(0, px_noise, uv.shape)
    if not np.all(np.isfinite(uv)) or not camera.in_image(uv).all():
        return None
    kp = np.c_[uv, conf]
    kp[conf == 0, :2] = 0.0
    vis = uv[conf > 0]
    bbox = [*(vis.min(axis=0) - 5), *(vis.max(axis=0) + 5)]
    return {"keypoints": kp.round(3).tolist(), "score": score, "bbox": [round(float(b), 2) for b in bbox]}


def write_walk(path: Path, camera, n_frames: int = 40, fps: float = 10.0, seed: int = 0,
               people=None) -> list[tuple[int, int, float, float]]:
    """Write a keypoints JSONL of people walking straight lines; returns truth rows (frame, id, x, y).

    ``people``: list of (start xy, velocity xy m/s, height m); default two people walking apart.
    """
    from occpos.estimate.body import BodyModel

    ratios = BodyModel.default().ratios
    rng = np.random.default_rng(seed)
    if people is None:
        people = [((3.0, 4.0), (0.8, 0.0), 1.70), ((6.0, 7.0), (0.0, -0.6), 1.85)]
    truth = []
    with open(path, "w") as fh:
        for i in range(n_frames):
            t = i / fps
            ppl = []
            for pid, (p0, v, h) in enumerate(people, start=1):
                xy = np.asarray(p0) + np.asarray(v) * t
                heading = float(np.arctan2(v[1], v[0]))
                pj = person_json(camera, xy, heading, h, ratios, rng)
                if pj is not None:
                    ppl.append(pj)
                    truth.append((i, pid, float(xy[0]), float(xy[1])))
            w, hh = camera.image_size
            fh.write(json.dumps({"format": "occpos-keypoints/1", "frame": i, "time": round(t, 6), "width": w,
                                 "height": hh, "people": ppl}) + "\n")
    return truth
