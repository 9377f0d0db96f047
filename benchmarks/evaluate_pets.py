#!/usr/bin/env python
"""PETS 2009 S2.L1 View_001 end-to-end accuracy (issue 4, section 6): pose -> body fit -> tracking -> MOD metrics.

Protocol:

1. keypoints of the whole video from the bundled pose model at 1280x960 px (``--keypoints`` reuses a cached
   file; otherwise the model runs here, a few minutes on 2 cores) with ``conf = track.low_score`` so partly
   hidden people reach the tracker's second pass; times = frame / 7 fps (PETS nominal rate), also for a cached
   file (whose own times may come from the AVI header's 10 fps);
2. body model fitted on frames 0-399 with the derived foot points as truth (``occpos body fit --truth``);
   where that command is not available the shipped default body model is used, and the output says so;
3. ``occpos track --keypoints`` on frames 400-794 (the method under test, and ``--method box``: the naive
   box-bottom-centre floor point the thesis replaced, same detections, same tracker);
4. truth: ``DERIVED_footpoint_world_View001.csv`` (mm -> m) for the (frame, id) pairs of
   ``PETS2009-S2L1-cropped.xml`` (people inside the tracking area). Estimates that the per-frame Hungarian
   (0.5 m gate) assigns to an annotated person *outside* the area are removed first (don't-care: they are
   correct detections of people the cropped annotation excludes), then ``occpos.evaluate.trajectory``
   (SIMULATE engineer's CLEAR-MOD evaluator) gives MODA, MODP (= 1 - mean matched distance / gate), precision,
   recall and matched errors;
5. hidden people: a target is "partly hidden" in a frame when its annotated box overlaps the lamp post or the
   sign (pixel regions below, read off frame 0) or overlaps by >= 10 % of its area the box of another annotated
   person whose box bottom is lower in the image (closer to the camera, so in front). Reported: their recall
   and matched error.

Also reported: the same tracks after the offline RTS smoother (``--smooth``), and, untracked, every detection
with score >= track.high_score estimated alone per frame (both methods), which shows what the tracker adds.

``--config CFG.yaml`` is passed to body fit, track and the per-frame rows (e.g. ``estimate: {box_cue: false}``);
``--body B.yaml`` skips the fit (experiments; with ``--tune`` only).

Usage: ``python benchmarks/evaluate_pets.py [--keypoints KP.jsonl] [--workdir runs/pets] [--json OUT.json]``
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
DATA = REPO.parent / "shared" / "data" / "pets2009-s2l1"
CAMERA = REPO / "calib" / "pets2009_view001.yaml"
FPS = 7.0                 # PETS 2009 nominal frame rate (data README: the AVI header's 10 fps is wrong)
FIT_FRAMES = (0, 399)     # issue 4 section 6
EVAL_FRAMES = (400, 794)
GATE = 0.5                # m, issue 4 section 6
POSE_IMGSZ = (1280, 960)  # px, issue 4 section 6
# Static occluders in View_001 pixels [x0, y0, x1, y1], read off frame 0 with a 50 px grid (measured here):
OCCLUDERS = {"lamp_post": (420, 55, 439, 394), "sign": (412, 200, 446, 245)}
PERSON_OVERLAP = 0.10     # fraction of a box's area covered by a closer person's box to call it hidden
CAMERA_CENTER = np.zeros(3)  # set in main() from CAMERA
MATCH_ERRORS: list[dict] = []  # per evaluate() call: (frame, person id) -> matched error (x, y) m


def shared_error(a: dict, b: dict) -> dict:
    """Correlation (per axis) of two runs' matched errors on the (frame, person) pairs both matched: near 1 means
    the two estimators make the same error, i.e. the error is in what they are compared with."""
    keys = sorted(set(a) & set(b))
    if len(keys) < 3:
        return {}
    ea, eb = np.array([a[k] for k in keys], float), np.array([b[k] for k in keys], float)
    return {"n": len(keys), "corr_x": float(np.corrcoef(ea[:, 0], eb[:, 0])[0, 1]),
            "corr_y": float(np.corrcoef(ea[:, 1], eb[:, 1])[0, 1])}


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def read_boxes(path: Path) -> dict[tuple[int, int], tuple[float, float, float, float]]:
    """PETS XML -> {(frame, id): (x0, y0, x1, y1)} pixels."""
    out = {}
    for fr in ET.parse(path).getroot().iter("frame"):
        f = int(fr.get("number"))
        for ob in fr.iter("object"):
            b = ob.find("box")
            h, w, xc, yc = (float(b.get(k)) for k in ("h", "w", "xc", "yc"))
            out[(f, int(ob.get("id")))] = (xc - w / 2, yc - h / 2, xc + w / 2, yc + h / 2)
    return out


def read_truth(path: Path) -> dict[tuple[int, int], tuple[float, float]]:
    with open(path) as fh:
        return {(int(r["frame"]), int(r["id"])): (float(r["X_mm"]) / 1000, float(r["Y_mm"]) / 1000)
                for r in csv.DictReader(fh)}


def _inter(a, b) -> float:
    w = min(a[2], b[2]) - max(a[0], b[0])
    h = min(a[3], b[3]) - max(a[1], b[1])
    return max(w, 0.0) * max(h, 0.0)


def hidden_set(targets: set, all_boxes: dict) -> dict[tuple[int, int], str]:
    """{(frame, id): reason} for targets partly hidden by the lamp post, the sign or a closer person."""
    by_frame: dict[int, list[int]] = {}
    for f, i in all_boxes:
        by_frame.setdefault(f, []).append(i)
    out = {}
    for f, i in targets:
        b = all_boxes.get((f, i))
        if b is None:
            continue
        area = (b[2] - b[0]) * (b[3] - b[1])
        for name, o in OCCLUDERS.items():
            if _inter(b, o) > 0:
                out[(f, i)] = name
        for j in by_frame[f]:
            if j != i:
                o = all_boxes[(f, j)]
                if o[3] > b[3] and _inter(b, o) >= PERSON_OVERLAP * area:
                    out[(f, i)] = "person"
    return out


def ensure_keypoints(path: Path | None, workdir: Path) -> Path:
    if path is not None and path.is_file():
        return path
    path = workdir / "keypoints_1280.jsonl"
    if path.is_file():
        return path
    import cv2

    from occpos.config import Config
    from occpos.pose.keypoints import KeypointsWriter
    from occpos.pose.model import PoseModel

    cfg = Config()
    model = PoseModel(imgsz=POSE_IMGSZ, conf=cfg.track.low_score, intra_op_threads=2)
    cap = cv2.VideoCapture(str(DATA / "video" / "vtest.avi"))
    tmp = path.with_suffix(".part")
    t0, i = time.time(), 0
    with KeypointsWriter(tmp) as w:
        while True:
            ok, img = cap.read()
            if not ok:
                break
            w.write(model.frame_keypoints(img, frame=i, time_s=i / FPS, source="vtest.avi"))
            i += 1
            if i % 100 == 0:
                log(f"pose: {i} frames, {time.time() - t0:.0f} s")
    tmp.rename(path)
    return path


def subset(src: Path, dst: Path, frames: tuple[int, int]) -> Path:
    """The frames ``frames`` (inclusive) of keypoints JSONL ``src`` -> ``dst``, each with time = frame / FPS (the
    protocol's time base: a cache written by ``occpos pose vtest.avi`` carries the AVI header's wrong 10 fps)."""
    with open(src) as fi, open(dst, "w") as fo:
        for line in fi:
            obj = json.loads(line)
            f = obj["frame"]
            if frames[0] <= f <= frames[1]:
                obj["time"] = round(f / FPS, 6)
                fo.write(json.dumps(obj, separators=(",", ":")) + "\n")
    return dst


CONFIG: Path | None = None  # --config: occpos config YAML for body fit, track and the per-frame rows


def _config_args() -> list[str]:
    return ["--config", str(CONFIG)] if CONFIG is not None else []


def fit_body(kp: Path, truth: dict, targets: set, workdir: Path) -> tuple[Path | None, str]:
    tpath = workdir / "truth_fit.csv"
    with open(tpath, "w") as fh:
        fh.write("frame,id,x,y\n")
        for (f, i), (x, y) in sorted(truth.items()):
            if FIT_FRAMES[0] <= f <= FIT_FRAMES[1] and (f, i) in targets:
                fh.write(f"{f},{i},{x:.4f},{y:.4f}\n")
    kfit = subset(kp, workdir / "keypoints_fit.jsonl", FIT_FRAMES)
    out = workdir / "body_pets.yaml"
    cmd = ["occpos", "body", "fit", "--camera", str(CAMERA), "--keypoints", str(kfit), "--truth", str(tpath),
           "-o", str(out), *_config_args()]
    r = subprocess.run(cmd, capture_output=True, text=True)
    (workdir / "body_fit.log").write_text(r.stdout + r.stderr)
    if r.returncode != 0:
        return None, f"default body model (occpos body fit failed, rc {r.returncode}: " \
                     f"{(r.stderr.strip().splitlines() or [''])[-1][:160]})"
    return out, f"fitted on frames {FIT_FRAMES[0]}-{FIT_FRAMES[1]} ({out})"


def track(kp: Path, body: Path | None, method: str, workdir: Path, extra: list[str]
          ) -> tuple[list[dict], dict, list[dict]]:
    """occpos track on the evaluation frames -> (online rows, summary, RTS-smoothed rows)."""
    from occpos.track.output import read_positions

    out = workdir / f"track_{method}"
    cmd = ["occpos", "track", "--camera", str(CAMERA), "--keypoints", str(kp), "-o", str(out), "--method", method,
           "--no-map", "--smooth", "-q", "--overwrite", *_config_args(), *extra]
    if body is not None:
        cmd += ["--body", str(body)]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({r.returncode}): {r.stderr.strip()}")
    return (read_positions(out / "positions.csv"), json.loads((out / "summary.json").read_text()),
            read_positions(out / "positions_smoothed.csv"))


def per_frame_rows(kp: Path, body: Path | None, method: str) -> list[dict]:
    """Untracked: every detection with score >= track.high_score, estimated alone (default height)."""
    from occpos.camera.model import Camera
    from occpos.config import load_config
    from occpos.estimate.baseline import box_bottom_estimate
    from occpos.estimate.body import BodyModel
    from occpos.estimate.estimator import PositionEstimator
    from occpos.pose.keypoints import iter_keypoints

    cfg = load_config(CONFIG)
    cam = Camera.load(CAMERA)
    est_cfg = dataclasses.replace(cfg.estimate, method=method) if method in ("wmean", "lsq") else cfg.estimate
    est = PositionEstimator(cam, BodyModel.load(body) if body else BodyModel.default(), est_cfg)
    rows = []
    for fk in iter_keypoints(kp):
        for j, p in enumerate(fk.people):
            if p.score < cfg.track.high_score:
                continue
            e = (box_bottom_estimate(cam, p, frame=fk.frame, time=fk.time) if method == "box"
                 else est.estimate(p, cfg.height.default, cfg.height.default_sigma, frame=fk.frame, time=fk.time))
            if e is not None:
                c = np.asarray(e.cov, float)
                rows.append({"frame": fk.frame, "time": fk.time, "track_id": 1000 * fk.frame + j,
                             "x": float(e.xy[0]), "y": float(e.xy[1]), "predicted": False,
                             "cov_xx": float(c[0, 0]), "cov_xy": float(c[0, 1]), "cov_yy": float(c[1, 1])})
    return rows


def drop_dont_care(rows: list[dict], truth: dict, targets: set) -> tuple[list[dict], int]:
    """Remove estimates matched (Hungarian, gate) to an annotated person outside the tracking area."""
    from scipy.optimize import linear_sum_assignment

    people: dict[int, list[tuple[int, tuple[float, float]]]] = {}
    for (f, i), xy in truth.items():
        people.setdefault(f, []).append((i, xy))
    by_frame: dict[int, list[int]] = {}
    for k, r in enumerate(rows):
        by_frame.setdefault(r["frame"], []).append(k)
    drop = set()
    for f, ks in by_frame.items():
        ppl = people.get(f, [])
        if not ppl:
            continue
        E = np.array([[rows[k]["x"], rows[k]["y"]] for k in ks])
        G = np.array([xy for _, xy in ppl])
        D = np.linalg.norm(E[:, None] - G[None], axis=-1)
        ri, ci = linear_sum_assignment(np.where(D <= GATE, D, 1e9))
        for a, b in zip(ri, ci, strict=True):
            if D[a, b] <= GATE and (f, ppl[b][0]) not in targets:
                drop.add(ks[a])
    return [r for k, r in enumerate(rows) if k not in drop], len(drop)


SLOW_WINDOW = 7           # frames (1 s at 7 fps): the moving average that splits slow from fast error


def error_structure(matches: dict, truth: dict, camera_center: np.ndarray, window: int = SLOW_WINDOW) -> dict:
    """Where the matched error lives: per-match error vectors (estimate - truth; ``matches`` of
    ``evaluate_trajectory``, truth positions looked up by (frame, id)) -> mean |.| of (a) each (track, person)
    pair's constant offset (pairs with >= 10 matches), (b) the slow part (centred ``window``-frame moving
    average along each pair, offset included), (c) the fast rest (error - slow part) and (d) what is left after
    removing each annotated person's own mean error (an oracle no estimator has: the ceiling of a per-person
    calibration); and the RMS along / across the camera's horizontal viewing ray. A slow part that two
    independent estimators share points at the truth (the annotations are interpolated between key frames and
    smoothed), not at jitter a filter could remove.
    """
    e = np.c_[np.asarray(matches["ex"], float), np.asarray(matches["ey"], float)]          # (M, 2) m
    if len(e) == 0:
        return {}
    frame = np.asarray(matches["frame"], np.int64)
    gts = [int(g) for g in matches["gt"]]
    pair = np.array([f"{t}|{g}" for t, g in zip(matches["track"], gts, strict=True)])
    const, slow = np.zeros_like(e), np.zeros_like(e)
    ker = np.ones(window) / window
    for key in np.unique(pair):
        idx = np.flatnonzero(pair == key)
        idx = idx[np.argsort(frame[idx], kind="stable")]
        const[idx] = e[idx].mean(axis=0) if len(idx) >= 10 else e[idx]
        if len(idx) >= window:
            pad = np.pad(e[idx], ((window // 2, window - 1 - window // 2), (0, 0)), mode="edge")
            slow[idx] = np.c_[np.convolve(pad[:, 0], ker, "valid"), np.convolve(pad[:, 1], ker, "valid")]
        else:
            slow[idx] = e[idx]
    person = np.array(gts)
    per_person = e.copy()
    for g in np.unique(person):  # an oracle that knew each person's constant error (body shape, annotator habit)
        sel = person == g
        per_person[sel] -= e[sel].mean(axis=0)
    g = np.array([truth[(int(f), i)] for f, i in zip(frame, gts, strict=True)], float)   # (M, 2) m
    u = g - np.asarray(camera_center, float)[:2]
    u /= np.linalg.norm(u, axis=1, keepdims=True)                                          # horizontal ray
    along, across = (e * u).sum(axis=1), e[:, 0] * u[:, 1] - e[:, 1] * u[:, 0]
    return {"pairs": int(len(np.unique(pair))), "mean_error": float(np.linalg.norm(e, axis=1).mean()),
            "pair_offset": float(np.linalg.norm(const, axis=1).mean()),
            "slow": float(np.linalg.norm(slow, axis=1).mean()),
            "fast": float(np.linalg.norm(e - slow, axis=1).mean()),
            "person_mean_removed": float(np.linalg.norm(per_person, axis=1).mean()),
            "along_ray_rms": float(np.sqrt(np.mean(along ** 2))),
            "across_ray_rms": float(np.sqrt(np.mean(across ** 2)))}


def evaluate(rows: list[dict], truth: dict, targets: set, hidden: dict) -> dict:
    from occpos.evaluate.trajectory import evaluate_trajectory

    kept, n_drop = drop_dont_care(rows, truth, targets)
    truth_rows = [{"frame": f, "id": i, "x": truth[(f, i)][0], "y": truth[(f, i)][1]}
                  for (f, i) in sorted(targets) if EVAL_FRAMES[0] <= f <= EVAL_FRAMES[1] and (f, i) in truth]
    res = evaluate_trajectory(kept, truth_rows, gate=GATE, frames=EVAL_FRAMES)
    m = res["matches"]
    hid = {k for k in hidden if EVAL_FRAMES[0] <= k[0] <= EVAL_FRAMES[1] and k in truth}
    sel = np.array([(int(f), int(g)) in hid for f, g in zip(m["frame"], m["gt"], strict=True)], bool)
    d_h = m["d"][sel]
    out = {k: res[k] for k in ("MODA", "MODP", "precision", "recall", "N_gt", "N_est") if k in res}
    for k in ("mean_error", "median_error", "p90_error", "max_error", "MOTA", "IDSW", "IDF1", "coverage95",
              "median_nees"):
        if k in res:
            out[k] = res[k]
    out["structure"] = error_structure(m, truth, CAMERA_CENTER)
    MATCH_ERRORS.append({(int(f), int(g)): (x, y) for f, g, x, y in zip(m["frame"], m["gt"], m["ex"], m["ey"],
                                                                        strict=True)})
    out.update({"dont_care_removed": n_drop, "hidden_N": len(hid), "hidden_recall": len(d_h) / max(len(hid), 1),
                "hidden_mean_error": float(np.mean(d_h)) if len(d_h) else float("nan"),
                "hidden_MODP": float(np.mean(1 - d_h / GATE)) if len(d_h) else float("nan")})
    return out


def _num(v: float | None, digits: int) -> str:
    """A table number, 'n/a' when None (rows without a covariance)."""
    return "n/a" if v is None else f"{v:.{digits}f}"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--keypoints", type=Path, help="cached keypoints JSONL of the whole video (1280 px)")
    ap.add_argument("--workdir", type=Path, default=REPO / "runs" / "pets", help="scratch folder (not committed)")
    ap.add_argument("--json", type=Path, help="write the results here as JSON")
    ap.add_argument("--method", default="wmean", help="method under test (wmean | lsq)")
    ap.add_argument("--no-fit", action="store_true", help="use the shipped body model instead of fitting")
    ap.add_argument("--body", type=Path, help="use this body model YAML instead of fitting (experiments)")
    ap.add_argument("--track-arg", action="append", default=[], help="extra argument for occpos track")
    ap.add_argument("--config", type=Path, help="occpos config YAML for body fit, track and the per-frame rows "
                    "(e.g. estimate.box_cue: false)")
    ap.add_argument("--tune", action="store_true", help="evaluate on the fit frames 0-399 instead (for choosing "
                    "tracker parameters without looking at the test frames)")
    ap.add_argument("--truth-shift", type=int, default=0, metavar="N",
                    help="annotation frame f is taken as video frame f + N (fit and evaluation; checks the "
                    "frame alignment of the annotations, use with --tune)")
    args = ap.parse_args()
    global EVAL_FRAMES, CONFIG, CAMERA_CENTER
    CONFIG = args.config
    from occpos.camera.model import Camera

    CAMERA_CENTER = Camera.load(CAMERA).center
    if args.tune:
        EVAL_FRAMES = FIT_FRAMES
    if not (DATA / "video" / "vtest.avi").is_file():
        log(f"PETS data not found under {DATA}")
        return 4
    args.workdir.mkdir(parents=True, exist_ok=True)
    kp = ensure_keypoints(args.keypoints, args.workdir)
    truth = read_truth(DATA / "DERIVED_footpoint_world_View001.csv")
    targets = set(read_boxes(DATA / "annotations" / "PETS2009-S2L1-cropped.xml"))
    all_boxes = read_boxes(DATA / "annotations" / "PETS2009-S2L1.xml")
    if args.truth_shift:
        n = args.truth_shift
        truth = {(f + n, i): v for (f, i), v in truth.items()}
        targets = {(f + n, i) for f, i in targets}
        all_boxes = {(f + n, i): v for (f, i), v in all_boxes.items()}
    hidden = hidden_set(targets, all_boxes)
    if args.body is not None:
        body, body_note = args.body, f"given ({args.body})"
    elif args.no_fit:
        body, body_note = None, "default body model (--no-fit)"
    else:
        body, body_note = fit_body(kp, truth, targets, args.workdir)
    log(f"body: {body_note}")
    keval = subset(kp, args.workdir / "keypoints_eval.jsonl", EVAL_FRAMES)
    results: dict = {"body": body_note, "keypoints": str(kp), "gate_m": GATE, "frames": list(EVAL_FRAMES),
                     "config": str(CONFIG) if CONFIG else "defaults",
                     "truth_shift": args.truth_shift,
                     "hidden_definition": {"occluders_px": OCCLUDERS, "person_overlap": PERSON_OVERLAP},
                     "evaluator": "occpos.evaluate.trajectory.evaluate_trajectory", "runs": {}}
    for method in (args.method, "box"):
        rows, summ, smoothed = track(keval, body, method, args.workdir, args.track_arg)
        results["runs"][f"{method} tracked"] = {**evaluate(rows, truth, targets, hidden),
                                                "tracks": len(summ["tracks"]), "fps": summ["fps"]}
        results["runs"][f"{method} tracked + RTS (offline)"] = evaluate(smoothed, truth, targets, hidden)
        results["runs"][f"{method} per-frame"] = evaluate(per_frame_rows(keval, body, method), truth, targets,
                                                          hidden)
    # MATCH_ERRORS: tracked, RTS, per-frame for the method, then the same three for box
    shared = {kind: shared_error(MATCH_ERRORS[i], MATCH_ERRORS[i + 3]) for i, kind in
              enumerate(("tracked", "tracked + RTS (offline)", "per-frame"))} if len(MATCH_ERRORS) == 6 else {}
    results["shared_error"] = {f"{args.method} vs box, {k}": v for k, v in shared.items()}
    hdr = ("| run | MODA | MODP | precision | recall | mean err (m) | inside 95 % | median NEES | hidden recall | "
           "hidden err (m) |")
    lines = [hdr, "|" + "---|" * 10]
    for name, r in results["runs"].items():
        lines.append(f"| {name} | {r['MODA']:.3f} | {r['MODP']:.3f} | {r['precision']:.3f} | {r['recall']:.3f} | "
                     f"{r.get('mean_error', float('nan')):.3f} | {_num(r.get('coverage95'), 3)} | "
                     f"{_num(r.get('median_nees'), 2)} | {r['hidden_recall']:.3f} | {r['hidden_mean_error']:.3f} |")
    lines += ["", f"Error structure (matched errors; slow = {SLOW_WINDOW}-frame moving average along each (track, "
              "person) pair, fast = the rest; mean |.| m):", "",
              "| run | mean err | pair offset | slow part | fast part | along-ray RMS | across-ray RMS | "
              "w/o each person's mean (oracle) |",
              "|" + "---|" * 8]
    for name, r in results["runs"].items():
        st = r.get("structure") or {}
        if st and "per-frame" not in name:  # per-frame rows have no tracks: no pairs to split
            lines.append(f"| {name} | {st['mean_error']:.3f} | {st['pair_offset']:.3f} | {st['slow']:.3f} | "
                         f"{st['fast']:.3f} | {st['along_ray_rms']:.3f} | {st['across_ray_rms']:.3f} | "
                         f"{st['person_mean_removed']:.3f} (MODP {1 - st['person_mean_removed'] / GATE:.3f}) |")
    if results["shared_error"]:
        lines += ["", "Shared error: correlation of the matched errors of the two methods on the (frame, person) pairs "
                  "both matched (x / y):", ""]
        lines += [f"- {k}: {v['corr_x']:.2f} / {v['corr_y']:.2f} (n {v['n']})"
                  for k, v in results["shared_error"].items() if v]
    table = "\n".join(lines)
    results["table"] = table
    print(f"body: {body_note}; hidden target-frames: {next(iter(results['runs'].values()))['hidden_N']}")
    print(table)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(results, indent=2, default=float) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
