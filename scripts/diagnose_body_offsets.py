#!/usr/bin/env python
"""How much error the body's keypoint offsets cause, and what removing them leaves (issue 4).

A simulated person (``occpos.simulate.body``: the nose ~0.10 m and the eyes ~0.08 m ahead of the body axis,
shoulders / hips / ears to the sides) stands at three landmarks of the thesis lab, facing 8 directions, seen by
the thesis camera with no pixel noise and body ratios exactly the model's. The estimator is given the true
height. Printed per case: the mean / max floor error of ``wmean`` and of the joint (position, height) solve
(:meth:`PositionEstimator.measure_body`), the error's component along the facing direction, and the height
the joint solve measures. Cases:

1. the default body model without its offsets (``estimate.body_offsets: false``): the error the thesis' model
   leaves. Its biases (eq. 4.7) are world-frame constants learned while a person turns 360 deg, so a body-frame
   offset (the face ahead of the axis) averages out of them and is left as an error that turns with the person;
2. the default body model with its offsets, turned by the heading the estimator measures
   (:mod:`occpos.estimate.heading`);
3. a person without offsets and a model without offsets, where every error must vanish.

Usage: ``python scripts/diagnose_body_offsets.py [--height 1.867]``
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

import numpy as np

from occpos.camera.model import Camera
from occpos.config import Config
from occpos.estimate.body import BodyModel
from occpos.estimate.estimator import PositionEstimator
from occpos.pose.keypoints import Person
from occpos.simulate.body import Body

REPO = Path(__file__).resolve().parents[1]
POSITIONS = [(4.712, 1.999), (5.275, 5.288), (6.996, 10.380)]  # m, thesis Table 4.1 landmarks 21, 32, 44
HEADINGS = np.linspace(0.0, 2.0 * np.pi, 8, endpoint=False)  # rad


def run(body: Body, est: PositionEstimator, cam: Camera) -> dict:
    err_w, err_j, along_w, heights = [], [], [], []
    for xy in POSITIONS:
        for h in HEADINGS:
            X = body.keypoints(np.array([xy]), np.array([h]), np.array([0.0]), np.array([False]), 1.4)
            kp = np.c_[cam.project(X.reshape(-1, 3)), np.full(17, 0.9)]
            person = Person(kp, 0.9, None, {})
            e = est.estimate(person, body.height, 0.01)
            m = est.measure_body(person)
            d = e.xy - np.asarray(xy)
            err_w.append(float(np.linalg.norm(d)))
            along_w.append(float(d @ np.array([np.cos(h), np.sin(h)])))
            err_j.append(float(np.linalg.norm(m.xy - np.asarray(xy))) if m is not None else np.nan)
            heights.append(m.height if m is not None else np.nan)
    return {"wmean": err_w, "joint": err_j, "along": along_w, "height": heights}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--height", type=float, default=1.867, help="person height (m; thesis Table 4.2 mean)")
    args = ap.parse_args()
    cam = Camera.load(REPO / "calib" / "thesis_irl_cam.yaml")
    model = BodyModel.default()
    flat_model = model.copy(offsets=np.zeros((17, 2)))
    base = Body.draw(args.height, np.random.default_rng(0), proportion_sigma=0.0)
    flat_body = Body(height=base.height, ratios=base.ratios, lateral=base.lateral * 0.0, forward=base.forward * 0.0,
                     arm_swing=base.arm_swing)
    cases = (("model w/o offsets", base, PositionEstimator(cam, model, replace(Config().estimate,
                                                                                body_offsets=False))),
             ("model with offsets", base, PositionEstimator(cam, model, Config().estimate)),
             ("no offsets anywhere", flat_body, PositionEstimator(cam, flat_model, Config().estimate)))
    print(f"person {args.height:.3f} m, exact model ratios, no pixel noise, {len(POSITIONS)} positions x "
          f"{len(HEADINGS)} headings, thesis camera; wmean given the true height")
    print(f"{'case':<22} {'wmean err mean/max (m)':>24} {'along facing (m)':>18} {'joint err mean/max (m)':>24} "
          f"{'joint height min..max (m)':>27}")
    for name, body, est in cases:
        r = run(body, est, cam)
        w, j, a, hh = (np.asarray(r[k]) for k in ("wmean", "joint", "along", "height"))
        print(f"{name:<22} {w.mean():>11.4f} / {w.max():<10.4f} {a.mean():>+18.4f} {np.nanmean(j):>11.4f} / "
              f"{np.nanmax(j):<10.4f} {np.nanmin(hh):>13.4f}..{np.nanmax(hh):<.4f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
