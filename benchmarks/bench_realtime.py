#!/usr/bin/env python
"""Real-time figures of ``occpos track`` (issue 16): PETS from the video file, and a live RTSP stream.

Measured in ONE run, per installed backend (onnxruntime, openvino), and printed next to the issue's targets:

1. the bare model's inference time: the bundled yolo11n-pose on a 1280x960 input (PETS frame 0, letterboxed as the
   pose stage does), ``engine.run`` only, median of ``--repeats``;
2. ``occpos track`` on PETS 2009 S2.L1 from the video file (``--fps 7``, camera calib/pets2009_view001.yaml,
   outputs included: positions.csv/.jsonl, keypoints.jsonl, annotated.avi, map.png, summary.json), a full pass
   every frame (overlapped stages, and once more with ``pose.overlap: false``: every stage in one thread) and
   ``pose.adaptive: 5``: frames/s of the loop (summary.json ``fps``) and of the whole process
   (model loading included), latency p50/p95/p99/max (capture = the frame's read time, so a file's latency
   includes the time a decoded frame waits in the queue: not a camera latency);
3. the adaptive run's recall against the full pass: detection recall of its keypoints against the full pass's
   (boxes matched by IoU >= 0.5, as benchmarks/bench_int8.py) and, when the run covers PETS frames 400-794 (not
   with ``--quick``), the tracking recall of benchmarks/evaluate_pets.py on each run's keypoints;
4. ``occpos pose`` from the video file: time per frame (its own frames/s, model loading excluded);
5. the RTSP test server (tests/sources/rtsp_server.py: GStreamer, a moving test pattern at 768x576, the PETS
   camera's size) at 10 and 25 frames/s for ``--duration`` s: frames/s processed, latency percentiles (capture =
   receive time), the share of frames dropped because the job was behind (stale frames after connecting not
   counted) and the latency trend (median latency per block of 50 frames; the backlog "grows" when the last
   third's median exceeds the first third's by more than one frame period).

Only measured figures are printed, with the machine (CPU model, cores, load average before and after). Do not
trust figures taken while other processes load the cores. ``--quick``: 60 PETS frames, 20 s of RTSP, 10 repeats.

Usage: ``python benchmarks/bench_realtime.py [--quick] [--duration 300] [--backends onnxruntime,openvino]``
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
VIDEO = REPO.parent / "shared" / "data" / "pets2009-s2l1" / "video" / "vtest.avi"
CAMERA = REPO / "calib" / "pets2009_view001.yaml"
IMGSZ = (1280, 960)
EVAL_FRAMES = (400, 794)  # benchmarks/evaluate_pets.py's evaluation frames
TARGETS = {"full_fps": 12.0, "adaptive_fps": 25.0, "recall_tol": 0.01, "pose_ratio": 0.6, "rtsp10_p99_ms": 250.0}
sys.path.insert(0, str(REPO / "benchmarks"))
sys.path.insert(0, str(REPO / "tests" / "sources"))


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def machine() -> dict:
    """CPU model, logical cores (and those this process may use), load average."""
    model = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": model, "cores": os.cpu_count(), "usable_cores": len(os.sched_getaffinity(0)),
            "load_avg": [round(v, 2) for v in os.getloadavg()]}


def installed_backends() -> list[str]:
    from occpos.pose.backends import installed_backends as inst

    return [b for b in inst() if b in ("onnxruntime", "openvino")]


def bare_inference_ms(backend: str, repeats: int) -> float:
    """Median ms of the model's inference alone on PETS frame 0 letterboxed to 1280x960 (the pose stage's input)."""
    import cv2

    from occpos.pose.letterbox import apply_letterbox, plan_letterbox
    from occpos.pose.model import PoseModel

    cap = cv2.VideoCapture(str(VIDEO))
    ok, img = cap.read()
    cap.release()
    model = PoseModel(imgsz=IMGSZ, backend=backend)
    h, w = img.shape[:2]
    blob = apply_letterbox(img, plan_letterbox((w, h), model.imgsz, model.stride, auto=model.rect))
    times = []
    for i in range(repeats + 2):
        t0 = time.perf_counter()
        model.engine.run(blob)
        if i >= 2:  # two warm-up runs
            times.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(times))


def _config(workdir: Path, name: str, pose: dict) -> Path:
    path = workdir / f"{name}.yaml"
    lines = ["pose:"] + [f"  {k}: {json.dumps(v)}" for k, v in pose.items()] + ["output:", "  keypoints: true"]
    path.write_text("\n".join(lines) + "\n")
    return path


def _cli(args: list[str]) -> list[str]:
    return [sys.executable, "-m", "occpos.cli", *args]


def track_pets(backend: str, adaptive: int, frames: int | None, workdir: Path, overlap: bool = True) -> dict:
    """``occpos track`` on the PETS video with every output; summary figures."""
    name = f"pets_{backend}_a{adaptive}" + ("" if overlap else "_sequential")
    out = workdir / name
    cfg = _config(workdir, name, {"backend": backend, "adaptive": adaptive, "overlap": overlap})
    cmd = _cli(["track", str(VIDEO), "--camera", str(CAMERA), "--fps", "7", "-o", str(out), "--overwrite", "-q",
                "--video", "--map", "--config", str(cfg)] + (["--max-frames", str(frames)] if frames else []))
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    s = json.loads((out / "summary.json").read_text())
    n = s["frames"]["processed"]
    return {"frames": n, "fps": s["fps"], "fps_process": round(n / wall, 3), "latency_ms": s["latency_ms"],
            "ms_per_frame": s["timings_ms_per_frame"], "keypoints": str(out / "keypoints.jsonl"),
            "first": s["frames"]["first"], "last": s["frames"]["last"]}


def pose_cli(backend: str, frames: int | None, workdir: Path) -> dict:
    """``occpos pose`` from the video file: its own frames/s (the loop, model loading excluded)."""
    cfg = _config(workdir, f"pose_{backend}", {"backend": backend})
    cmd = _cli(["pose", str(VIDEO), "-o", str(workdir / f"pose_{backend}.jsonl"), "--imgsz", "1280x960",
                "--config", str(cfg)] + (["--max-frames", str(frames)] if frames else []))
    res = subprocess.run(cmd, check=True, capture_output=True, text=True)
    m = re.search(r"wrote .*: (\d+) frames, .* ([0-9.]+) frames/s", res.stdout + res.stderr)
    if m is None:
        raise RuntimeError(f"occpos pose printed no frame rate: {res.stdout[-300:]}")
    fps = float(m.group(2))
    return {"frames": int(m.group(1)), "fps": fps, "ms_per_frame": round(1e3 / fps, 2)}


def recall_vs_full(full: dict, adaptive: dict, workdir: Path) -> dict:
    """Detection recall of the adaptive run against the full pass; tracking recall of both where measurable."""
    from bench_int8 import compare, read_frames, tracking

    det = compare(read_frames(Path(full["keypoints"])), read_frames(Path(adaptive["keypoints"])), 0.5)
    out = {"detection_recall": det["recall"], "detection_precision": det["precision"],
           "kp_error_median_px": det["kp_error_median_px"]}
    if full["first"] == 0 and full["last"] >= EVAL_FRAMES[1] and adaptive["last"] >= EVAL_FRAMES[1]:
        out["tracking_recall_full"] = tracking(Path(full["keypoints"]), workdir)["recall"]
        out["tracking_recall_adaptive"] = tracking(Path(adaptive["keypoints"]), workdir)["recall"]
    return out


def trend(summary: dict, fps: float) -> dict:
    """The latency trend of a live run: block medians, their slope (ms per minute), first vs last third."""
    t = summary.get("latency_trend_ms") or {}
    p50 = np.asarray(t.get("p50") or [], float)
    if len(p50) < 3 or not fps:
        return {"blocks": len(p50), "grows": None}
    block_s = t["frames_per_block"] / fps
    slope = float(np.polyfit(np.arange(len(p50)) * block_s / 60.0, p50, 1)[0])
    k = len(p50) // 3
    first, last = float(np.median(p50[:k])), float(np.median(p50[-k:]))
    return {"blocks": len(p50), "slope_ms_per_min": round(slope, 2), "first_third_ms": round(first, 1),
            "last_third_ms": round(last, 1), "grows": last - first > 1e3 / fps}


def _wait_started(out: Path, proc: subprocess.Popen, timeout: float = 120.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.poll() is None and not (out / "positions.csv").exists():
        time.sleep(0.1)


def rtsp_run(backend: str, fps: int, duration: float, workdir: Path) -> dict:
    """``occpos track rtsp://...`` for ``duration`` s after it started, stopped by SIGINT; summary figures."""
    from rtsp_server import RtspServer, rtsp_unavailable

    why = rtsp_unavailable()
    if why:
        return {"skipped": why}
    name = f"rtsp_{backend}_{fps}"
    out = workdir / name
    cfg = _config(workdir, name, {"backend": backend})
    with RtspServer(width=768, height=576, fps=fps) as srv:
        proc = subprocess.Popen(_cli(["track", srv.url, "--camera", str(CAMERA), "-o", str(out), "--overwrite",
                                      "-q", "--config", str(cfg)]), stdout=subprocess.DEVNULL,
                                stderr=subprocess.PIPE, text=True)
        _wait_started(out, proc)
        time.sleep(duration)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    if proc.returncode != 130:
        raise RuntimeError(f"track {srv.url}: exit {proc.returncode}: {err[-500:]}")
    s = json.loads((out / "summary.json").read_text())
    st = s["frames"]["source_stats"]
    behind = st["dropped"] - st["stale"]
    return {"frames": s["frames"]["processed"], "fps": s["fps"], "latency_ms": s["latency_ms"],
            "read": st["read"], "dropped_behind": behind, "stale": st["stale"],
            "dropped_share": round(behind / max(st["read"] - st["stale"], 1), 4), "trend": trend(s, s["fps"] or 0)}


def _lat(d: dict | None) -> str:
    return "/".join(f"{d[k]:.0f}" for k in ("p50", "p95", "p99", "max")) if d else "-"


def _verdict(ok: bool | None) -> str:
    return "-" if ok is None else ("met" if ok else "NOT met")


def report(res: dict) -> str:
    """The measured figures as Markdown tables, then the issue's targets with met / NOT met."""
    lines = [f"machine: {res['machine']['cpu']}, {res['machine']['cores']} cores "
             f"({res['machine']['usable_cores']} usable), load average before {res['machine']['load_avg']}, "
             f"after {res['load_after']}", "",
             "| backend | bare inference ms | track full fps (process) | one thread fps | latency ms "
             "p50/p95/p99/max | track adaptive 5 fps (process) | latency ms | adaptive det. recall vs full | "
             "pose ms/frame |", "|" + "---|" * 9]
    for b, r in res["backends"].items():
        f, a, rc = r["full"], r["adaptive"], r["recall"]
        lines.append(f"| {b} | {r['bare_ms']:.1f} | {f['fps']:.2f} ({f['fps_process']:.2f}) | "
                     f"{r['sequential']['fps']:.2f} | {_lat(f['latency_ms'])} "
                     f"| {a['fps']:.2f} ({a['fps_process']:.2f}) | {_lat(a['latency_ms'])} | "
                     f"{rc['detection_recall']:.3f} | {r['pose']['ms_per_frame']:.1f} |")
    lines += ["", "| backend | RTSP fps | processed fps | latency ms p50/p95/p99/max | dropped (behind) | "
              "trend ms/min | first/last third ms | backlog grows |", "|" + "---|" * 8]
    for b, r in res["backends"].items():
        for fps, x in r["rtsp"].items():
            if "skipped" in x:
                lines.append(f"| {b} | {fps} | skipped: {x['skipped']} |||||")
                continue
            t = x["trend"]
            lines.append(f"| {b} | {fps} | {x['fps']} | {_lat(x['latency_ms'])} | {100 * x['dropped_share']:.1f} % "
                         f"| {t.get('slope_ms_per_min', '-')} | {t.get('first_third_ms', '-')}/"
                         f"{t.get('last_third_ms', '-')} | {t['grows']} |")
    lines += ["", "Targets (issue 16, done when):"]
    ort = res["backends"].get("onnxruntime", {}).get("bare_ms")
    for b, r in res["backends"].items():
        rc = r["recall"]
        dr = (rc["tracking_recall_adaptive"] - rc["tracking_recall_full"]) if "tracking_recall_full" in rc else None
        r10 = r["rtsp"].get(10, {})
        p99 = (r10.get("latency_ms") or {}).get("p99")
        lines += [f"- {b}: full pass {r['full']['fps']:.2f} frames/s >= {TARGETS['full_fps']:g}: "
                  f"{_verdict(r['full']['fps'] >= TARGETS['full_fps'])}",
                  f"- {b}: adaptive 5 {r['adaptive']['fps']:.2f} frames/s >= {TARGETS['adaptive_fps']:g}: "
                  f"{_verdict(r['adaptive']['fps'] >= TARGETS['adaptive_fps'])}; tracking recall change "
                  + (f"{100 * dr:+.1f} % (within +-1 %: {_verdict(abs(dr) <= TARGETS['recall_tol'])})"
                     if dr is not None else "not measured (needs the whole video: run without --quick)"),
                  f"- {b}: occpos pose {r['pose']['ms_per_frame']:.1f} ms/frame <= 0.6 x onnxruntime bare "
                  f"{ort:.1f} ms = {0.6 * ort:.1f} ms: {_verdict(r['pose']['ms_per_frame'] <= 0.6 * ort)}"
                  if ort else f"- {b}: pose ratio: onnxruntime not measured",
                  f"- {b}: RTSP 10 frames/s p99 {p99 if p99 is None else round(p99)} ms <= 250 and no growing "
                  "backlog "
                  f"(run of {res['duration_s']:g} s): "
                  + (_verdict(p99 <= TARGETS["rtsp10_p99_ms"] and r10["trend"]["grows"] is False)
                     if p99 is not None else "-")]
    return "\n".join(lines)


def run_backend(backend: str, args: argparse.Namespace, workdir: Path) -> dict:
    log(f"{backend}: bare inference")
    r: dict = {"bare_ms": bare_inference_ms(backend, args.repeats)}
    log(f"{backend}: track PETS, full pass")
    r["full"] = track_pets(backend, 0, args.frames, workdir)
    log(f"{backend}: track PETS, full pass, stages in one thread (pose.overlap false)")
    r["sequential"] = track_pets(backend, 0, args.frames, workdir, overlap=False)
    log(f"{backend}: track PETS, adaptive 5")
    r["adaptive"] = track_pets(backend, 5, args.frames, workdir)
    r["recall"] = recall_vs_full(r["full"], r["adaptive"], workdir)
    log(f"{backend}: occpos pose")
    r["pose"] = pose_cli(backend, args.frames, workdir)
    r["rtsp"] = {}
    for fps in args.rtsp_fps:
        log(f"{backend}: RTSP {fps} frames/s for {args.duration:g} s")
        r["rtsp"][fps] = rtsp_run(backend, fps, args.duration, workdir)
    return r


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="60 PETS frames, 20 s of RTSP, 10 repeats (a check that "
                    "the script works, not figures to report)")
    ap.add_argument("--frames", type=int, default=None, help="PETS frames per run (default: the whole video)")
    ap.add_argument("--duration", type=float, default=300.0, help="seconds of each RTSP run")
    ap.add_argument("--rtsp-fps", type=lambda s: [int(v) for v in s.split(",")], default=[10, 25],
                    help="RTSP frame rates, comma separated")
    ap.add_argument("--repeats", type=int, default=50, help="bare inference runs (median)")
    ap.add_argument("--backends", default="", help="comma separated (default: every installed one)")
    ap.add_argument("--workdir", type=Path, default=REPO / "runs" / "realtime", help="scratch folder")
    ap.add_argument("--json", type=Path, help="write the figures here as JSON")
    args = ap.parse_args()
    if args.quick:
        args.frames, args.duration, args.repeats = args.frames or 60, min(args.duration, 20.0), 10
    if not VIDEO.is_file():
        log(f"PETS video not found: {VIDEO}")
        return 4
    args.workdir.mkdir(parents=True, exist_ok=True)
    res: dict = {"machine": machine(), "quick": args.quick, "frames": args.frames, "duration_s": args.duration,
                 "backends": {}}
    for b in [b for b in args.backends.split(",") if b] or installed_backends():
        res["backends"][b] = run_backend(b, args, args.workdir)
    res["load_after"] = [round(v, 2) for v in os.getloadavg()]
    print(report(res))
    if args.json:
        args.json.write_text(json.dumps(res, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
