#!/usr/bin/env python
"""Accuracy benchmark over the shipped scenes (and PETS 2009 when available) -> docs/accuracy.md.

Protocol (issue 5, section 3):

1. ``occpos simulate`` every scene in ``scenes/`` (seed 0; the body-fit scene with seed 1, so the fitted body
   model is tested on other people's proportions than it was fitted on);
2. ``occpos body fit`` on ``thesis_bias`` (a person turning 360 deg on six landmarks, thesis eq. 4.7) -> a body
   model used for every scene seen by the thesis camera; the WILDTRACK scene uses the shipped default body model
   (biases are camera-specific);
3. per method (``box`` = box-bottom baseline, ``ankles`` = ankles only, ``wmean`` = thesis weighted mean,
   ``lsq`` = least squares):
   - *Kalman*: ``occpos track --keypoints --method M --body B`` (one camera), or ``occpos fuse`` with
     ``estimate.method: M`` for the multi-camera scene (fusion supports wmean and lsq only);
   - *raw*: every detection scoring >= ``track.high_score`` estimated alone per frame with the estimator API
     (default height ``height.default``; no tracking, no height memory); single-camera scenes only;
4. ``occpos.evaluate.trajectory.evaluate_trajectory`` (gate 0.5 m) against truth.csv: mean / p90 / max of the
   matched floor errors and MODA. For the landmark scenes (thesis_static, thesis_occluded) only frames in which
   the person stands on a landmark are scored, and the thesis-style landmark table error (|mean - landmark|,
   mean over visits) is given separately.
5. PETS 2009 S2.L1: ``benchmarks/evaluate_pets.py`` (TRACK engineer) when its cached keypoints exist in
   ``runs/pets`` (or ``--pets`` forces the pose run, minutes on 2 cores).

Usage: ``python benchmarks/benchmark_accuracy.py [--workdir runs/accuracy] [--out docs/accuracy.md] [--quick]``
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

from occpos.atomic import write_text_atomic

REPO = Path(__file__).resolve().parents[1]
SCENES = ["thesis_static", "thesis_occluded", "thesis_walk", "crossing", "wildtrack_multicam"]
LANDMARK_SCENES = {"thesis_static", "thesis_occluded"}
MULTI = {"wildtrack_multicam"}
METHODS = ["box", "ankles", "wmean", "lsq"]
FUSE_METHODS = {"wmean", "lsq"}
GATE = 0.5          # m, MVDet/WILDTRACK convention
FIT_SEED = 1        # seed of the body-fit recording (evaluation scenes use seed 0)
SPREAD_SEEDS = (0, 2, 3, 4)  # other simulated people (seed 1 = the body-fit person's body: left out)
SPREAD_SCENES = ("thesis_static", "thesis_occluded", "thesis_walk")


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def run(cmd: list[str], logfile: Path) -> subprocess.CompletedProcess:
    r = subprocess.run(cmd, capture_output=True, text=True)
    logfile.write_text(" ".join(cmd) + "\n" + r.stdout + r.stderr)
    return r


def simulate(name: str, work: Path, seed: int, frames: int | None) -> Path:
    out = work / f"sim_{name}_s{seed}"
    cmd = ["occpos", "simulate", str(REPO / "scenes" / f"{name}.yaml"), "-o", str(out), "--seed", str(seed)]
    if frames:
        cmd += ["--frames", str(frames)]
    r = run(cmd, work / f"simulate_{name}.log")
    if r.returncode:
        raise SystemExit(f"simulate {name} failed: {r.stderr.strip()}")
    return out


def fit_body(work: Path, frames: int | None) -> tuple[Path | None, str]:
    sim = simulate("thesis_bias", work, FIT_SEED, frames)
    out = work / "body_fit.yaml"
    r = run(["occpos", "body", "fit", "--camera", str(sim / "irl.yaml"), "--keypoints", str(sim / "irl.jsonl"),
             "--landmarks", str(sim / "landmarks.csv"), "--visits", str(sim / "visits.csv"), "-o", str(out)],
            work / "body_fit.log")
    if r.returncode:
        last = (r.stderr.strip().splitlines() or ["?"])[-1][:200]
        return None, f"shipped default body model (occpos body fit failed, rc {r.returncode}: {last})"
    return out, f"fitted by `occpos body fit` on thesis_bias (seed {FIT_SEED}, {sim.name})"


def read_positions(path: Path) -> list[dict]:
    """positions.csv -> row dicts, with the covariance columns (m^2) when the file has them (NaN in a row without)."""
    from occpos.evaluate.io import COV_KEYS, read_positions_csv

    t = read_positions_csv(path)
    rows = [{"frame": int(f), "time": float(tm), "track_id": tid, "x": float(x), "y": float(y),
             "predicted": bool(p)} for f, tm, tid, x, y, p in
            zip(t["frame"], t["time"], t["track_id"], t["x"], t["y"], t["predicted"], strict=True)]
    if all(k in t for k in COV_KEYS):
        for r, xx, xy, yy in zip(rows, *(t[k] for k in COV_KEYS), strict=True):
            r.update(cov_xx=float(xx), cov_xy=float(xy), cov_yy=float(yy))
    return rows


def tracked(sim: Path, method: str, body: Path | None, work: Path) -> list[dict] | None:
    out = work / f"trk_{sim.name}_{method}"
    cmd = ["occpos", "track", "-c", str(sim / "irl.yaml"), "-k", str(sim / "irl.jsonl"), "-o", str(out),
           "--method", method, "--no-video", "--no-map", "-q", "--overwrite"]
    if body is not None:
        cmd += ["--body", str(body)]
    r = run(cmd, work / f"trk_{sim.name}_{method}.log")
    if r.returncode:
        log(f"track {sim.name} {method} failed: {r.stderr.strip()[-200:]}")
        return None
    return read_positions(out / "positions.csv")


def fused(sim: Path, method: str, work: Path) -> list[dict] | None:
    import yaml

    cfg = work / f"fuse_{method}.yaml"
    cfg.write_text(yaml.safe_dump({"estimate": {"method": method}}))
    out = work / f"fuse_{sim.name}_{method}"
    cmd = ["occpos", "fuse", "-o", str(out), "--config", str(cfg), "-q", "--overwrite"]
    for cam in sorted(p.stem for p in sim.glob("*.jsonl")):
        cmd += ["--camera", str(sim / f"{cam}.yaml"), "--keypoints", str(sim / f"{cam}.jsonl")]
    r = run(cmd, work / f"fuse_{sim.name}_{method}.log")
    if r.returncode:
        log(f"fuse {sim.name} {method} failed: {r.stderr.strip()[-200:]}")
        return None
    return read_positions(out / "positions.csv")


def per_frame(sim: Path, method: str, body: Path | None) -> list[dict]:
    """Untracked: each detection with score >= track.high_score estimated alone (default height), with its own
    covariance (m^2)."""
    import numpy as np

    from occpos.camera.model import Camera
    from occpos.config import Config
    from occpos.estimate.baseline import ankles_estimate, box_bottom_estimate
    from occpos.estimate.body import BodyModel
    from occpos.estimate.estimator import PositionEstimator
    from occpos.pose.keypoints import iter_keypoints

    cfg = Config()
    cfg.estimate.method = method if method in ("wmean", "lsq") else cfg.estimate.method
    cam = Camera.load(sim / "irl.yaml")
    bm = BodyModel.load(body) if body else BodyModel.default()
    est = PositionEstimator(cam, bm, cfg.estimate)
    rows = []
    for fk in iter_keypoints(sim / "irl.jsonl"):
        for j, p in enumerate(fk.people):
            if p.score < cfg.track.high_score:
                continue
            if method == "box":
                e = box_bottom_estimate(cam, p, frame=fk.frame, time=fk.time)
            elif method == "ankles":
                e = ankles_estimate(cam, p, bm, frame=fk.frame, time=fk.time)
            else:
                e = est.estimate(p, cfg.height.default, cfg.height.default_sigma, frame=fk.frame, time=fk.time)
            if e is not None:
                c = np.asarray(e.cov, float)
                rows.append({"frame": fk.frame, "time": fk.time, "track_id": f"{fk.frame}_{j}",
                             "x": float(e.xy[0]), "y": float(e.xy[1]), "predicted": False,
                             "cov_xx": float(c[0, 0]), "cov_xy": float(c[0, 1]), "cov_yy": float(c[1, 1])})
    return rows


def truth_rows(sim: Path) -> list[dict]:
    from occpos.evaluate.io import read_truth_csv

    t = read_truth_csv(sim / "truth.csv")
    return [{"frame": int(f), "id": g, "x": float(x), "y": float(y)}
            for f, g, x, y in zip(t["frame"], t["id"], t["x"], t["y"], strict=True)]


def score(rows: list[dict], sim: Path, name: str, include_predicted: bool = True) -> dict:
    from occpos.evaluate.trajectory import evaluate_trajectory

    truth = truth_rows(sim)
    frames = (min(r["frame"] for r in truth), max(r["frame"] for r in truth))
    out: dict = {}
    if name in LANDMARK_SCENES:
        from occpos.evaluate.io import read_landmarks_csv, read_visits_csv
        from occpos.evaluate.landmarks import evaluate_visits

        lms = read_landmarks_csv(sim / "landmarks.csv")
        vis = read_visits_csv(sim / "visits.csv", lms)
        keep = set()
        for v in vis:
            keep |= set(range(int(v["start"]), int(v["end"]) + 1))
        truth = [r for r in truth if r["frame"] in keep]
        rows_eval = [r for r in rows if r["frame"] in keep]
        lm = evaluate_visits(rows, lms, vis) if rows else None
        out["landmark_mean_error"] = lm["summary"]["mean_error"] if lm else float("nan")
        out["landmark_max_error"] = lm["summary"]["max_error"] if lm else float("nan")
    else:
        rows_eval = rows
    res = evaluate_trajectory(rows_eval, truth, gate=GATE, frames=frames, include_predicted=include_predicted)
    out.update({k: res[k] for k in ("MODA", "MODP", "precision", "recall", "mean_error", "p90_error", "max_error",
                                    "MOTA", "IDF1", "IDSW", "N_gt", "TP", "coverage95", "median_nees")})
    return out


def honesty(r: dict) -> str:
    """'inside 95 % / median NEES' of a scored run (``score``): 'n/a' where its rows carry no covariance."""
    c, n = r.get("coverage95"), r.get("median_nees")
    return "n/a" if c is None or n is None else f"{c:.3f} / {n:.2f}"


def track_height(outdir: Path) -> float:
    """Median height (m) of the rows whose height is known in OUTDIR/positions.csv (NaN when none)."""
    import csv

    try:
        with open(outdir / "positions.csv", newline="") as fh:
            hs = sorted(float(r["height"]) for r in csv.DictReader(fh)
                        if r["height_known"].lower() in ("1", "true"))
    except OSError:
        return float("nan")
    return hs[len(hs) // 2] if hs else float("nan")


def _mm(r: dict | None) -> str:
    return "n/a" if r is None else f"{r['mean_error']:.3f} / {r['max_error']:.3f}; cov {honesty(r)}"


def _lm(r: dict | None) -> str:
    return "n/a" if r is None else f"{r['landmark_mean_error']:.3f} / {r['landmark_max_error']:.3f}"


def noise_model(name: str, frames: int | None) -> str:
    from occpos.simulate.detector import DetectorModel
    from occpos.simulate.scene import load_scene

    sc = load_scene(REPO / "scenes" / f"{name}.yaml")
    d = DetectorModel.from_dict(sc.detector)
    parts = [f"detector convention {d.convention}",
             f"pixel_sigma {d.pixel_sigma:g} x person px height (hip; COCO OKS ratios per type)",
             f"miss kp {d.miss_keypoint:g}", f"miss person {d.miss_person:g}"]
    if d.false_positives:
        parts.append(f"FP {d.false_positives:g}/frame")
    if d.invented_ankle:
        parts.append(f"invented ankle {d.invented_ankle:g}")
    if d.frame_drop:
        parts.append(f"frame drop {d.frame_drop:g}")
    if d.time_jitter:
        parts.append(f"time jitter {d.time_jitter * 1000:g} ms")
    occ = f"{len(sc.occluders)} occluders" if sc.occluders else "no occluders"
    n = min(sc.n_frames, frames) if frames else sc.n_frames
    return (f"{len(sc.cameras)} cam, {len(sc.people)} people, {n} frames @ {sc.fps:g} Hz, {occ}; "
            + ", ".join(parts))


def cell(r: dict | None, several: bool) -> str:
    if r is None:
        return "n/a"
    if r["mean_error"] != r["mean_error"]:
        return f"none within {GATE} m"
    s = f"{r['mean_error']:.3f} / {r['p90_error']:.3f} / {r['max_error']:.3f}"
    if several:
        s += f"; MODA {r['MODA']:.3f}"
    return s + f"; cov {honesty(r)}"


def pets(work: Path, force: bool) -> tuple[str, dict | None]:
    script = REPO / "benchmarks" / "evaluate_pets.py"
    if not script.is_file():
        return "benchmarks/evaluate_pets.py does not exist: PETS not evaluated", None
    caches = [work / "pets" / "keypoints_1280.jsonl", REPO / "runs" / "pets" / "keypoints_1280.jsonl"]
    cache = next((c for c in caches if c.is_file()), None)
    if cache is None and not force:
        return ("PETS not run: no cached pose keypoints (" + ", ".join(str(c) for c in caches) + "); pass "
                "--pets to run the pose model (minutes on 2 cores)"), None
    out = work / "pets.json"
    cmd = [sys.executable, str(script), "--json", str(out), "--workdir", str(work / "pets")]
    if cache is not None:
        cmd += ["--keypoints", str(cache)]
    r = run(cmd, work / "pets.log")
    if r.returncode or not out.is_file():
        return f"benchmarks/evaluate_pets.py failed (rc {r.returncode}); see {work / 'pets.log'}", None
    return "benchmarks/evaluate_pets.py (View_001, frames 400-794, body fitted on frames 0-399)", \
        json.loads(out.read_text())


# PETS checks on the training frames 0-399 only (evaluate_pets.py --tune): annotation alignment and the tracker's
# motion parameters at 7 frames/s. Frames 400-794 are development data too (docs/protocol.md).
PETS_SHIFTS = (-1, 0, 1)
PETS_GRID = ((1.5, 0.10), (0.7, 0.10), (3.0, 0.10), (1.5, 0.05), (1.5, 0.15))  # (process_noise, meas_sigma_floor)


def pets_checks(work: Path) -> list[dict]:
    """evaluate_pets.py --tune runs: truth shifted by PETS_SHIFTS frames, then the PETS_GRID tracker settings."""
    import yaml

    script = REPO / "benchmarks" / "evaluate_pets.py"
    cache = next((c for c in (work / "pets" / "keypoints_1280.jsonl", REPO / "runs" / "pets" / "keypoints_1280.jsonl")
                  if c.is_file()), None)
    if cache is None:
        return []
    runs = [({"truth_shift": n}, ["--truth-shift", str(n)]) for n in PETS_SHIFTS if n != 0]
    for pn, floor in PETS_GRID:
        cfg = work / f"pets_tune_{pn}_{floor}.yaml"
        cfg.write_text(yaml.safe_dump({"track": {"process_noise": pn, "meas_sigma_floor": floor}}))
        runs.append(({"process_noise": pn, "meas_sigma_floor": floor, "truth_shift": 0},
                     ["--track-arg=--config", f"--track-arg={cfg}"]))
    nobox = work / "pets_tune_no_box_cue.yaml"  # the default tracker without the box-bottom cue (body fit too)
    nobox.write_text(yaml.safe_dump({"estimate": {"box_cue": False}}))
    runs.append(({"box_cue": False, "truth_shift": 0}, ["--config", str(nobox)]))
    out = []
    for i, (setting, extra) in enumerate(runs):
        js = work / f"pets_tune_{i}.json"
        cmd = [sys.executable, str(script), "--tune", "--keypoints", str(cache), "--workdir",
               str(work / f"pets_tune_{i}"), "--json", str(js), *extra]
        r = run(cmd, work / f"pets_tune_{i}.log")
        if r.returncode or not js.is_file():
            log(f"PETS check {setting} failed (rc {r.returncode})")
            continue
        res = json.loads(js.read_text())
        out.append({"setting": setting, "runs": res["runs"], "shared_error": res.get("shared_error", {})})
        log(f"PETS check {setting}: done")
    return out


def pets_error_note(checks: list[dict], pets_res: dict | None = None) -> list[str]:
    """Markdown lines: where the keypoints-only estimator's tracked error on frames 0-399 lives (slow / fast,
    evaluate_pets.error_structure) and how much of it the box method shares (the 'box_cue false' check); and,
    from the evaluation frames (``pets_res``), what an oracle removing each person's own mean error leaves."""
    c = next((c for c in checks if c["setting"].get("box_cue") is False), None)
    if c is None:
        return []
    k = next((x for x in c["runs"] if x.endswith(" tracked") and not x.startswith("box")), None)
    st, bx = (c["runs"].get(k) or {}).get("structure"), (c["runs"].get("box tracked") or {}).get("structure")
    sh = c.get("shared_error") or {}
    m = k[: -len(" tracked")] if k else ""
    tr, rts = sh.get(f"{m} vs box, tracked"), sh.get(f"{m} vs box, tracked + RTS (offline)")
    if not (st and bx and tr and rts):
        return []
    return [f"Where the error lives (frames 0-399, keypoints only, `evaluate_pets.py --tune` error-structure "
            f"table): tracked mean error {st['mean_error']:.3f} m, of which the slow part (1 s moving average "
            f"along each track-person pair) is {st['slow']:.3f} m and the fast rest {st['fast']:.3f} m (box "
            f"method: {bx['slow']:.3f} / {bx['fast']:.3f} m). The keypoint and the box method's tracked errors "
            f"correlate at r = {tr['corr_x']:.2f} / {tr['corr_y']:.2f} (x / y; {rts['corr_x']:.2f} / "
            f"{rts['corr_y']:.2f} after RTS). Two estimators from different image cues share a slow error that "
            "no filter removes; the annotations were placed on key frames, interpolated and smoothed (the "
            "dataset's README, OpenTraj), so that shared slow error is most likely the truth's (not proven: both cues "
            "come from one network, which could err slowly in the same way). MODP >= 0.75 needs a mean matched "
            "error <= 0.125 m." + _oracle_sentence(pets_res), ""]


def _oracle_sentence(pets_res: dict | None) -> str:
    """' Even an oracle ...' from the evaluation run's tracked error structure, or '' without one."""
    runs = (pets_res or {}).get("runs") or {}
    k = next((x for x in runs if x.endswith(" tracked") and not x.startswith("box")), None)
    st = (runs.get(k) or {}).get("structure") or {}
    if "person_mean_removed" not in st:
        return ""
    r = runs.get(f"{k} + RTS (offline)", {}).get("structure") or {}
    rts = (f" ({r['person_mean_removed']:.3f} m, MODP {1 - r['person_mean_removed'] / GATE:.3f}, after RTS)"
           if "person_mean_removed" in r else "")
    return (f" On frames 400-794, even an oracle that knew every annotated person's own mean error (body shape, "
            f"clothing, the annotator's box habit) and removed it would leave a tracked mean error of "
            f"{st['person_mean_removed']:.3f} m (MODP {1 - st['person_mean_removed'] / GATE:.3f}){rts}: the rest "
            "changes within each person over seconds.")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--workdir", type=Path, default=REPO / "runs" / "accuracy", help="scratch folder")
    ap.add_argument("--out", type=Path, default=REPO / "docs" / "accuracy.md", help="Markdown report")
    ap.add_argument("--quick", action="store_true", help="first 150 frames of each scene (smoke run)")
    ap.add_argument("--scenes", default=",".join(SCENES), help="comma-separated scene names (default: all)")
    ap.add_argument("--pets", action="store_true", help="run the PETS evaluation even without cached keypoints")
    ap.add_argument("--no-pets-checks", action="store_true", help="skip the PETS training-frame checks (alignment, "
                    "tracker parameters; ~5 min)")
    ap.add_argument("--seeds", default=",".join(map(str, SPREAD_SEEDS)),
                    help="seeds of the per-person spread table (wmean on the thesis scenes; '' = none)")
    args = ap.parse_args()
    work = args.workdir
    work.mkdir(parents=True, exist_ok=True)
    frames = 150 if args.quick else None
    t0 = time.time()
    body, body_note = fit_body(work, frames)
    log(f"body: {body_note}")
    results: dict = {"body": body_note, "gate_m": GATE, "scenes": {}}
    for name in [n.strip() for n in args.scenes.split(",") if n.strip()]:
        if name not in SCENES:
            raise SystemExit(f"unknown scene {name!r} (have {', '.join(SCENES)})")
        sim = simulate(name, work, 0, frames)
        scene_res: dict = {"noise": noise_model(name, frames)}
        for m in METHODS:
            if name in MULTI:
                rows = fused(sim, m, work) if m in FUSE_METHODS else None
                scene_res[f"{m} kalman"] = score(rows, sim, name) if rows is not None else None
                scene_res[f"{m} kalman measured only"] = (score(rows, sim, name, include_predicted=False)
                                                          if rows is not None else None)
                scene_res[f"{m} raw"] = None
            else:
                rows = tracked(sim, m, body, work)
                scene_res[f"{m} kalman"] = score(rows, sim, name) if rows is not None else None
                scene_res[f"{m} kalman measured only"] = (score(rows, sim, name, include_predicted=False)
                                                          if rows is not None else None)
                scene_res[f"{m} raw"] = score(per_frame(sim, m, body), sim, name)
            log(f"{name} {m}: done ({time.time() - t0:.0f} s)")
        results["scenes"][name] = scene_res
    seeds = [int(x) for x in args.seeds.split(",") if x.strip()]
    spread: dict = {}
    for name in [n for n in SPREAD_SCENES if n in results["scenes"]] if seeds else []:
        for seed in seeds:
            if seed == 0:
                sr = results["scenes"][name]
                spread[(name, seed)] = (sr["wmean raw"], sr["wmean kalman"],
                                        track_height(work / f"trk_sim_{name}_s0_wmean"))
                continue
            sim = simulate(name, work, seed, frames)
            rows = tracked(sim, "wmean", body, work)
            spread[(name, seed)] = (score(per_frame(sim, "wmean", body), sim, name),
                                    score(rows, sim, name) if rows is not None else None,
                                    track_height(work / f"trk_{sim.name}_wmean"))
        log(f"{name} seed spread: done ({time.time() - t0:.0f} s)")
    results["seed_spread"] = {f"{k[0]} s{k[1]}": {"raw": v[0], "kalman": v[1], "track_height": v[2]}
                              for k, v in spread.items()}
    pets_note, pets_res = pets(work, args.pets)
    results["pets"] = {"note": pets_note, "result": pets_res}
    checks = pets_checks(work) if pets_res is not None and not args.no_pets_checks else []
    results["pets_checks"] = checks
    (work / "accuracy.json").write_text(json.dumps(results, indent=2, default=float) + "\n")
    # ------------------------------------------------------------------ report
    cols = [f"{m} {k}" for m in METHODS for k in ("raw", "kalman")]
    several = {"thesis_walk", "crossing", "wildtrack_multicam"}
    lines = ["# Accuracy benchmark", "",
             f"Generated by `python benchmarks/benchmark_accuracy.py{' --quick' if args.quick else ''}` "
             f"({time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, {time.time() - t0:.0f} s). "
             "Synthetic scenes from `scenes/` (seed 0) through `occpos simulate`; body model: " + body_note + ".",
             "", "Covariance honesty next to every error: *cov* = the share of matched truths inside the reported "
             "95 % ellipse / the median NEES of the matches (ideal 0.95 / 1.39 for 2 dof; `occpos evaluate --truth` "
             "prints the same two numbers for any run; 'n/a' where a method's rows carry no covariance). *raw* "
             "rows carry the estimate's own covariance, *kalman* rows the track's (filter + slow part).",
             "", "Cells: matched floor error **mean / p90 / max (m)**, per frame, per-frame Hungarian within "
             f"{GATE} m (MVDet/WILDTRACK CLEAR-MOD); MODA where several people walk. *raw* = every detection "
             "estimated alone per frame (default height 1.75 m, no tracking); *kalman* = `occpos track --method` "
             "(single camera) or `occpos fuse` (multi-camera; wmean/lsq only); their predicted (coasting) rows count "
             "as outputs, so a track coasting after its person left is a false positive. Landmark scenes are "
             "scored only while the person stands on a landmark.", "",
             "| scene | " + " | ".join(cols) + " |", "|---|" + "---|" * len(cols)]
    for name, sr in results["scenes"].items():
        lines.append(f"| {name} | " + " | ".join(cell(sr[c], name in several) for c in cols) + " |")
    lines += ["", "Thesis-style landmark table error (|mean estimate - landmark|, mean / max over visits, m):", "",
              "| scene | " + " | ".join(cols) + " |", "|---|" + "---|" * len(cols)]
    for name in LANDMARK_SCENES & set(results["scenes"]):
        sr = results["scenes"][name]
        lines.append(f"| {name} | " + " | ".join(
            "n/a" if sr[c] is None else f"{sr[c]['landmark_mean_error']:.3f} / {sr[c]['landmark_max_error']:.3f}"
            for c in cols) + " |")
    lines += ["", "Recall / MODA / IDF1 of the tracked (kalman) runs, and MODA / precision when the predicted "
              "(coasting) rows are left out (`occpos evaluate --exclude-predicted`):", "",
              "| scene | " + " | ".join(f"{m} kalman" for m in METHODS) + " |", "|---|" + "---|" * len(METHODS)]
    for name, sr in results["scenes"].items():
        lines.append(f"| {name} | " + " | ".join(
            "n/a" if sr[f"{m} kalman"] is None else
            f"R {sr[f'{m} kalman']['recall']:.3f}, MODA {sr[f'{m} kalman']['MODA']:.3f}, "
            f"IDF1 {sr[f'{m} kalman']['IDF1']:.3f}; w/o coasting MODA "
            f"{sr[f'{m} kalman measured only']['MODA']:.3f}, P {sr[f'{m} kalman measured only']['precision']:.3f}, "
            f"cov {honesty(sr[f'{m} kalman measured only'])}"
            for m in METHODS) + " |")
    if spread:
        lines += ["", "Other simulated people (wmean; seed N draws the person's body proportions and the noise; the "
                  f"body model is fitted on the seed-{FIT_SEED} person, whose seed is left out). Error mean / max (m), "
                  "landmark scenes also the landmark table error (mean / max over visits), and the median height "
                  "of the track while known (truth 1.867 m):", "",
                  "| scene | seed | wmean raw | wmean kalman | landmark raw | landmark kalman | track height |",
                  "|---|---|---|---|---|---|---|"]
        for name in SPREAD_SCENES:
            keys = [k for k in spread if k[0] == name]
            for k in keys:
                raw, kal, h = spread[k]
                lm = name in LANDMARK_SCENES
                lines.append(f"| {name} | {k[1]} | {_mm(raw)} | {_mm(kal)} | {_lm(raw) if lm else ''} | "
                             f"{_lm(kal) if lm else ''} | {h:.3f} |")
            if keys:
                mean = [sum(spread[k][i]["mean_error"] for k in keys) / len(keys) for i in (0, 1)]
                lines.append(f"| {name} | mean | {mean[0]:.3f} | {mean[1]:.3f} | | | |")
    lines += ["", "## Noise model (per scene, `detector` section of the scene file)", ""]
    lines += [f"- **{name}**: {sr['noise']}" for name, sr in results["scenes"].items()]
    lines += ["", "Keypoint noise: std = pixel_sigma x the person's pixel height x (COCO OKS sigma of the keypoint "
              "type / that of the hip); confidences N(0.85, 0.08) clipped to [0.3, 1], face keypoints x0.6 when "
              "facing away; hidden keypoints (ray blocked by an occluder) and keypoints outside the image are "
              "not reported, except invented ankles at the occluder edge with confidence 0.15-0.35 (thesis "
              "Table 5.2). People come from the simulator's own anthropometry (occpos.simulate.anthropometry: "
              "Drillis & Contini / Winter ratios, ANSUR II statures where a scene gives no height), not from the "
              "estimator's body model: ratio spread 2.5 % per keypoint group and person, a slowly varying "
              "keypoint bias per person (AR(1), 2 cm per axis, tau 2 s) and the detector convention's systematic "
              "offsets (yolo / openpose / anatomical, Needham et al. 2021 sizes); walking swings ankles "
              "+-stride/4 and lifts the swinging foot; walks start and stop with 2 m/s^2 (more on short hops "
              "between close landmarks, the path timing is kept).", "",
              "## PETS 2009 S2.L1 (real video)", "", pets_note, ""]
    if pets_res and "table" in pets_res:
        lines += [pets_res["table"], ""]
        lines += ["Protocol: PETS is development data (docs/protocol.md): the body model is fitted on frames 0-399 "
                  "and frames 400-794 are tracked with the defaults, but several defaults (`_BOX_PIXEL_SIGMA`, the "
                  "old `track.meas_sigma_floor`, the coast-out-of-view rule) were chosen while looking at frames "
                  "400-794, so these are not held-out figures. Partly hidden: the annotated box "
                  "overlaps the lamp post, the sign, or >= 10 % of a closer person's box. The wmean/lsq rows use "
                  "the box-bottom cue (`estimate.box_cue`, default on: the detection box's bottom centre as one more "
                  "floor point while the legs are seen; its body-model entry fitted on frames 0-399 too); the "
                  "check 'box_cue false' below is the keypoints-only estimator.", ""]
    if checks:
        lines += ["PETS checks on the training frames 0-399 (`benchmarks/evaluate_pets.py --tune`, body fitted on the "
                  "same frames, so optimistic in absolute terms; for comparing settings only). Truth shift N: "
                  "annotation frame f taken as video frame f + N (fit and scoring).", "",
                  "| setting | tracked MODA | tracked MODP | tracked err (m) | hidden recall | RTS MODP | "
                  "per-frame MODP |",
                  "|---|---|---|---|---|---|---|"]
        for c in checks:
            st = c["setting"]
            if "box_cue" in st:
                name = "default tracker, estimate.box_cue false (keypoints only)"
            else:
                name = (f"truth shift {st['truth_shift']:+d}" if "process_noise" not in st else
                        f"process_noise {st['process_noise']:g} m/s^2, meas_sigma_floor {st['meas_sigma_floor']:g} m"
                        + (" (default)" if (st["process_noise"], st["meas_sigma_floor"]) == PETS_GRID[0] else ""))
            rr = c["runs"]
            k = next((x for x in rr if x.endswith(" tracked") and not x.startswith("box")), None)
            if k is None:
                continue
            m = k[: -len(" tracked")]
            t, s_, f = rr[k], rr.get(f"{m} tracked + RTS (offline)", {}), rr.get(f"{m} per-frame", {})
            lines.append(f"| {name} | {t['MODA']:.3f} | {t['MODP']:.3f} | {t.get('mean_error', float('nan')):.3f} | "
                         f"{t['hidden_recall']:.3f} | {s_.get('MODP', float('nan')):.3f} | "
                         f"{f.get('MODP', float('nan')):.3f} |")
        lines.append("")
        lines += pets_error_note(checks, pets_res)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(args.out, "\n".join(lines) + "\n")
    print("\n".join(lines))
    log(f"wrote {args.out} ({time.time() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
