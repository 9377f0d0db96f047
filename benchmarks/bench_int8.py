#!/usr/bin/env python
"""The int8 pose model (yolo11n-pose-int8) against the full one (yolo11n-pose) on PETS 2009 S2.L1 (issue 16).

Both models at 1280x960 px on onnxruntime, the same conf (0.25, ``pose.conf``), on the whole video (``--step 2``:
every 2nd frame for the detection comparison only). Printed:

1. detection recall of the int8 model against the full model's detections (per frame, boxes matched one to one by
   the Hungarian method on box IoU >= ``--iou``), its precision (int8 detections without a full-model match),
   both also for the full model's confident detections (score >= 0.5);
2. keypoint error of the matched pairs in original pixels, median and p95, over the keypoints the full model is
   confident of (confidence >= 0.5);
3. tracking on PETS with each model's keypoints: ``benchmarks/evaluate_pets.py`` (body fitted on frames 0-399,
   ``occpos track`` on 400-794, CLEAR-MOD against the derived foot points): MODA, MODP, precision, recall;
4. the median inference time per frame of each model, measured here in the same run (on a loaded machine it
   only compares the two).

``--full-keypoints`` reuses a cached full-model file (conf 0.25, same frames); ``--check-frames N`` (default 5)
runs the full model on the first N frames and checks that the cache equals it (boxes within 1 px), so a cache from
another model or setting is refused. Accuracy does not depend on machine load; the times do.

Usage: ``python benchmarks/bench_int8.py [--full-keypoints KP.jsonl] [--step 1] [--workdir runs/int8]``
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
VIDEO = REPO.parent / "shared" / "data" / "pets2009-s2l1" / "video" / "vtest.avi"
FPS = 7.0
IMGSZ = (1280, 960)
CONFIDENT = 0.5  # detection score / keypoint confidence called confident


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def run_model(name: str, out: Path, step: int, conf: float, max_frames: int | None = None) -> float:
    """``name``'s keypoints of every ``step``-th frame -> ``out`` (occpos-keypoints/1); median inference s."""
    import cv2

    from occpos.pose.keypoints import KeypointsWriter
    from occpos.pose.model import PoseModel

    model = PoseModel(name, imgsz=IMGSZ, conf=conf, backend="onnxruntime", intra_op_threads=2)
    cap = cv2.VideoCapture(str(VIDEO))
    times: list[float] = []
    tmp = out.with_suffix(".part")
    t0, i = time.time(), 0
    with KeypointsWriter(tmp) as w:
        while max_frames is None or i < max_frames:
            ok, img = cap.read()
            if not ok:
                break
            if i % step == 0:
                w.write(model.frame_keypoints(img, frame=i, time_s=i / FPS, source=VIDEO.name))
                times.append(model.last_timing["inference"])
            i += 1
            if i % 100 == 0:
                log(f"{name}: {i} frames, {time.time() - t0:.0f} s")
    cap.release()
    tmp.rename(out)
    return float(np.median(times))


def read_frames(path: Path) -> dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """frame -> ((D, 4) boxes px, (D,) scores, (D, 17, 3) keypoints)."""
    out = {}
    with open(path) as fh:
        for line in fh:
            d = json.loads(line)
            ppl = d["people"]
            out[int(d["frame"])] = (np.array([p["bbox"] for p in ppl], float).reshape(-1, 4),
                                    np.array([p["score"] for p in ppl], float),
                                    np.array([p["keypoints"] for p in ppl], float).reshape(-1, 17, 3))
    return out


def box_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(A, 4), (B, 4) boxes [x0, y0, x1, y1] px -> (A, B) IoU."""
    lo = np.maximum(a[:, None, :2], b[None, :, :2])
    hi = np.minimum(a[:, None, 2:], b[None, :, 2:])
    inter = np.prod(np.clip(hi - lo, 0, None), axis=2)
    area = lambda x: np.prod(x[:, 2:] - x[:, :2], axis=1)  # noqa: E731
    return inter / (area(a)[:, None] + area(b)[None, :] - inter + 1e-12)


def compare(full: dict, int8: dict, iou_min: float) -> dict:
    """Detection recall / precision of int8 against full and the keypoint errors of the matched pairs."""
    from scipy.optimize import linear_sum_assignment

    n_full = n_int8 = n_match = n_conf = n_conf_match = 0
    errors: list[np.ndarray] = []
    extra_scores: list[np.ndarray] = []  # scores of int8 detections without a full-model match
    for f in sorted(set(full) & set(int8)):
        (fb, fs, fk), (ib, i_s, ik) = full[f], int8[f]
        n_full, n_int8, n_conf = n_full + len(fb), n_int8 + len(ib), n_conf + int((fs >= CONFIDENT).sum())
        if not len(fb) or not len(ib):
            extra_scores.append(i_s)
            continue
        iou = box_iou(fb, ib)
        r, c = linear_sum_assignment(-iou)
        ok = iou[r, c] >= iou_min
        r, c = r[ok], c[ok]
        extra_scores.append(np.delete(i_s, c))
        n_match += len(r)
        n_conf_match += int((fs[r] >= CONFIDENT).sum())
        vis = fk[r, :, 2] >= CONFIDENT                                      # (M, 17)
        d = np.linalg.norm(fk[r, :, :2] - ik[c, :, :2], axis=2)             # (M, 17) px
        errors.append(d[vis])
    err = np.concatenate(errors) if errors else np.zeros(0)
    extra = np.concatenate(extra_scores) if extra_scores else np.zeros(0)
    return {"frames": len(set(full) & set(int8)), "full_detections": n_full, "int8_detections": n_int8,
            "matched": n_match, "recall": n_match / max(n_full, 1), "precision": n_match / max(n_int8, 1),
            "confident_full_detections": n_conf, "recall_confident": n_conf_match / max(n_conf, 1),
            "int8_unmatched": int(extra.size),
            "int8_unmatched_score_median": float(np.median(extra)) if extra.size else None,
            "int8_unmatched_confident": int((extra >= CONFIDENT).sum()),
            "keypoints_compared": int(err.size),
            "kp_error_median_px": float(np.median(err)) if err.size else None,
            "kp_error_p95_px": float(np.percentile(err, 95)) if err.size else None}


def check_cache(cache: Path, workdir: Path, n: int, conf: float) -> None:
    """The cached full-model file must equal a fresh run on its first ``n`` frames (boxes within 1 px)."""
    fresh = workdir / "full_check.jsonl"
    run_model("yolo11n-pose", fresh, 1, conf, max_frames=n)
    a, b = read_frames(cache), read_frames(fresh)
    for f in range(n):
        if a[f][0].shape != b[f][0].shape or (len(a[f][0]) and np.abs(a[f][0] - b[f][0]).max() > 1.0):
            raise SystemExit(f"{cache}: frame {f} differs from yolo11n-pose at {IMGSZ} conf {conf} on "
                             "onnxruntime: not a cache of this setting")
    log(f"{cache}: first {n} frames equal a fresh onnxruntime run (boxes within 1 px)")


def tracking(kp: Path, workdir: Path) -> dict:
    """evaluate_pets.py on one keypoints file: the 'wmean tracked' run's CLEAR-MOD figures."""
    out = workdir / f"eval_{kp.stem}.json"
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}")
    subprocess.run([sys.executable, str(REPO / "benchmarks" / "evaluate_pets.py"), "--keypoints", str(kp),
                    "--workdir", str(workdir / f"eval_{kp.stem}"), "--json", str(out)], check=True,
                   stdout=subprocess.DEVNULL, env=env)  # evaluate_pets.py runs the 'occpos' command
    r = json.loads(out.read_text())["runs"]["wmean tracked"]
    return {k: r[k] for k in ("MODA", "MODP", "precision", "recall")}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--full-keypoints", type=Path, help="cached full-model keypoints (yolo11n-pose, 1280x960, "
                    "conf 0.25, every frame); default: computed here")
    ap.add_argument("--int8-keypoints", type=Path, help="int8 keypoints written by an earlier run of this script "
                    "(reused when it exists, else written there)")
    ap.add_argument("--workdir", type=Path, default=REPO / "runs" / "int8", help="scratch folder (not committed)")
    ap.add_argument("--step", type=int, default=1, help="every N-th frame (the detection comparison; tracking "
                    "needs every frame: step 1)")
    ap.add_argument("--conf", type=float, default=0.25, help="person score kept by both models")
    ap.add_argument("--iou", type=float, default=0.5, help="box IoU that makes a match")
    ap.add_argument("--check-frames", type=int, default=5, help="frames of a cache checked against a fresh run")
    ap.add_argument("--no-tracking", action="store_true", help="skip the evaluate_pets.py runs")
    ap.add_argument("--json", type=Path, help="write the results here")
    args = ap.parse_args()
    if not VIDEO.is_file():
        log(f"PETS video not found: {VIDEO}")
        return 4
    args.workdir.mkdir(parents=True, exist_ok=True)
    res: dict = {"video": str(VIDEO), "imgsz": list(IMGSZ), "conf": args.conf, "step": args.step,
                 "backend": "onnxruntime"}
    full = args.full_keypoints
    if full is None:
        full = args.workdir / f"full_step{args.step}.jsonl"
        res["full_inference_ms"] = 1e3 * run_model("yolo11n-pose", full, args.step, args.conf)
    elif args.check_frames:
        check_cache(full, args.workdir, args.check_frames, args.conf)
    int8 = args.int8_keypoints or args.workdir / f"int8_step{args.step}.jsonl"
    if args.int8_keypoints is None or not int8.is_file():
        res["int8_inference_ms"] = 1e3 * run_model("yolo11n-pose-int8", int8, args.step, args.conf)
    res["detection"] = compare(read_frames(full), read_frames(int8), args.iou)
    if not args.no_tracking and args.step == 1:
        res["tracking"] = {"full": tracking(full, args.workdir), "int8": tracking(int8, args.workdir)}
    print(json.dumps(res, indent=2))
    if args.json:
        args.json.write_text(json.dumps(res, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
