"""The main job behind ``occpos track``: frames or a keypoints file -> tracked floor positions and all outputs.

Outputs in OUTDIR: ``positions.csv`` + ``positions.jsonl`` (flushed per frame), ``summary.json`` (written at
the end, also after Ctrl-C / SIGTERM, then marked ``interrupted``; temp file + rename), and on request
``positions_smoothed.csv/.jsonl`` (RTS, after the run), ``annotated.avi`` (MJPG, frame by frame), ``map.png``
and ``keypoints.jsonl`` (the pose stage's output).
"""

from __future__ import annotations

import dataclasses
import json
import platform
import time as _time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from occpos.atomic import write_text_atomic
from occpos.errors import InputError, OccposError, SourceError
from occpos.jsonable import jsonable


@dataclass
class TrackJob:
    """Everything ``occpos track`` was asked to do (CLI options, already parsed)."""

    outdir: Path
    camera: Path
    source: str | None = None
    keypoints: Path | None = None
    body: Path | None = None
    config: Path | None = None
    video: bool | None = None
    map: bool | None = None
    smooth: bool | None = None
    method: str | None = None
    max_frames: int | None = None
    rescale: bool = False
    publish: str | None = None
    landmarks: Path | None = None
    fps: float | None = None
    progress: bool = True
    argv: list[str] = field(default_factory=list)


def _versions() -> dict:
    import cv2
    import filterpy
    import scipy

    from occpos import __version__

    out = {"occpos": __version__, "python": platform.python_version(), "numpy": np.__version__,
           "scipy": scipy.__version__, "opencv": cv2.__version__, "filterpy": filterpy.__version__}
    try:
        import onnxruntime

        out["onnxruntime"] = onnxruntime.__version__
    except ImportError:  # pragma: no cover - a declared dependency
        pass
    return out


def _write_json(path: Path, data: dict) -> None:
    """summary.json: NumPy values as numbers/lists, paths as strings, NaN written as NaN; other objects: TypeError."""
    write_text_atomic(path, json.dumps(jsonable(data, unknown="raise"), indent=2) + "\n")


class _Timer:
    """Accumulated wall time per stage (s)."""

    def __init__(self) -> None:
        self.total: dict[str, float] = {}

    def add(self, stage: str, dt: float) -> None:
        self.total[stage] = self.total.get(stage, 0.0) + dt


def _keypoint_frames(job: TrackJob, stats: Any, size: tuple[int, int] | None = None) -> Iterator[Any]:
    """Frames of ``--keypoints``: occpos JSONL (streamed), an OpenPose JSON folder/file or a COCO results JSON
    (other pose estimators), with the camera's image size where the format has none and times = frame / --fps."""
    from occpos.pose.formats import iter_any_keypoints

    yield from iter_any_keypoints(job.keypoints, size=size, fps=job.fps, stats=stats)


def run_track(job: TrackJob) -> dict:
    """Run the job; returns the summary (also written to OUTDIR/summary.json). KeyboardInterrupt is re-raised
    after every output is closed and the summary is written with ``interrupted: true``."""
    from occpos.camera.model import Camera
    from occpos.config import load_config
    from occpos.progress import Progress
    from occpos.track.output import PositionsWriter
    from occpos.track.pipeline import TrackPipeline

    t_start = _time.perf_counter()
    cfg = load_config(job.config)
    if job.smooth is not None:
        cfg.track.smooth = job.smooth
    if job.video is not None:
        cfg.output.video = job.video
    if job.map is not None:
        cfg.output.map = job.map
    if job.method is not None:
        if job.method not in ("wmean", "lsq", "box", "ankles"):
            raise InputError(f"--method: expected wmean, lsq, box or ankles, got {job.method!r}")
        if job.method in ("wmean", "lsq"):
            cfg.estimate.method = job.method
    if job.max_frames is not None and job.max_frames < 1:
        raise InputError(f"--max-frames: expected a positive number of frames, got {job.max_frames}")
    if job.source is None and job.keypoints is None:
        raise InputError("give a SOURCE (video, folder, webcam, rtsp:// URL) or --keypoints KP.jsonl "
                         "(or an OpenPose JSON folder / COCO results JSON)")
    camera = Camera.load(job.camera)
    if not camera.has_pose:
        raise InputError(f"{job.camera}: camera has no extrinsics (rvec/tvec); run 'occpos calibrate extrinsics'")
    body = None
    if job.body is not None:
        from occpos.estimate.body import BodyModel

        body = BodyModel.load(job.body)
    landmarks = []
    if job.landmarks is not None:
        from occpos.viz.floor_map import load_landmarks

        landmarks = load_landmarks(job.landmarks)
    if job.keypoints is not None and not Path(job.keypoints).exists():
        raise InputError(f"{job.keypoints}: keypoints file or folder not found")

    # ---------------------------------------------------------------- inputs
    from occpos.pose.keypoints import KeypointsWriter, ReadStats

    source = None
    pose = None
    kp_stats = ReadStats()
    source_info: dict = {}
    if job.source is not None:
        from occpos.sources import open_source

        source = open_source(job.source, queue_size=cfg.pose.queue_size, fps=job.fps)
        source_info = {"spec": str(job.source), "name": source.name, "size": list(source.size), "fps": source.fps,
                       "frame_count": source.frame_count}
        camera = camera.check_size(source.size, rescale=job.rescale, source=f"frames of {job.source}")
    if job.keypoints is None:
        from occpos.pose.model import PoseModel

        # run the detector down to track.low_score so partly hidden people reach the tracker's second pass
        pose_cfg = dataclasses.replace(cfg.pose, conf=min(cfg.pose.conf, cfg.track.low_score))
        pose = PoseModel.from_config(pose_cfg)
        # pose.adaptive = N >= 1: full passes every N frames, crops around known people in between
        from occpos.pose.adaptive import maybe_adaptive

        pose = maybe_adaptive(pose, pose_cfg)
    total = job.max_frames
    n_avail = source.frame_count if (source is not None and job.keypoints is None) else None
    if job.keypoints is not None and Path(job.keypoints).is_file() and Path(job.keypoints).suffix == ".jsonl":
        with open(job.keypoints, "rb") as fh:  # progress total: one line per frame (cheap next to parsing)
            n_avail = sum(1 for line in fh if line.strip())
    if n_avail:
        total = min(total, n_avail) if total else n_avail

    outdir = Path(job.outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    timer = _Timer()
    pipeline = TrackPipeline(camera, body, cfg, method=job.method)
    writer = PositionsWriter(outdir)
    kp_writer = KeypointsWriter(outdir / "keypoints.jsonl") if (pose is not None and cfg.output.keypoints) else None
    publisher = None
    if job.publish:
        try:
            from occpos.fuse.mqtt import EstimatePublisher
        except ImportError as exc:
            raise SourceError(f"--publish: MQTT publishing is not available ({exc})") from None
        publisher = EstimatePublisher(job.publish, camera.name, cfg.mqtt)
    video = None
    roi = None
    if pose is not None:
        roi = _pose_roi(cfg, camera)
    frames = 0
    first_frame = last_frame = None
    interrupted = False
    error: str | None = None
    pending: OccposError | None = None
    checked_size: tuple[int, int] | None = None
    all_rows: list = []
    t_loop = _time.perf_counter()
    try:
        with Progress("tracking", total=total, unit="frames", enabled=job.progress) as bar:
            frame_iter = _frames(job, source, kp_stats, tuple(camera.image_size))
            while True:
                t0 = _time.perf_counter()
                item = next(frame_iter, None)
                if item is None:
                    break
                fk, image, index, ftime = item
                t1 = _time.perf_counter()
                timer.add("read", t1 - t0)
                if fk is None:  # a video frame: run the pose model
                    fk = pose.frame_keypoints(image, frame=index, time_s=ftime, source=source.name, roi=roi)
                    timer.add("pose", _time.perf_counter() - t1)
                    if kp_writer is not None:
                        kp_writer.write(fk)
                elif (fk.width, fk.height) != checked_size:
                    camera_checked = camera.check_size((fk.width, fk.height), rescale=job.rescale,
                                                       source=f"keypoints frames in {job.keypoints}")
                    if camera_checked is not camera and checked_size is None:
                        camera = camera_checked
                        pipeline = TrackPipeline(camera, body, cfg, method=job.method)
                    checked_size = (fk.width, fk.height)
                res = pipeline.process(fk)
                t2 = _time.perf_counter()
                writer.write(res.rows)
                if cfg.output.map:
                    all_rows.extend(res.rows)
                t3 = _time.perf_counter()
                timer.add("write", t3 - t2)
                if publisher is not None:
                    publisher.publish(fk.frame, fk.time, res.estimates)
                    timer.add("publish", _time.perf_counter() - t3)
                if cfg.output.video:
                    t4 = _time.perf_counter()
                    from occpos.viz.overlay import VideoAnnotator, annotate

                    if image is None:
                        image = np.full((camera.image_size[1], camera.image_size[0], 3), 64, np.uint8)
                    if video is None:
                        fps = (source.fps if source is not None else None) or job.fps
                        video = VideoAnnotator(outdir / "annotated.avi", fps or 10.0,
                                               (image.shape[1], image.shape[0]))
                    video.write(annotate(image, camera, res))
                    timer.add("video", _time.perf_counter() - t4)
                frames += 1
                first_frame = fk.frame if first_frame is None else first_frame
                last_frame = fk.frame
                el = _time.perf_counter() - t_loop
                bar.advance(fps=f"{frames / max(el, 1e-9):.1f}", tracks=len(res.rows))
                if job.max_frames is not None and frames >= job.max_frames:
                    break
    except KeyboardInterrupt:
        interrupted = True
    except OccposError as exc:  # e.g. a malformed keypoints line: outputs so far stay valid, summary says why
        error, pending = str(exc), exc
    finally:
        writer.close()
        if kp_writer is not None:
            kp_writer.close()
        if video is not None:
            video.close()
        if publisher is not None:
            publisher.close()
        if source is not None:
            source.close()
    timer.add("estimate", pipeline.timings["estimate"])
    timer.add("track", pipeline.timings["track"])
    loop_s = _time.perf_counter() - t_loop

    outputs = {"positions": str(writer.csv_path), "positions_jsonl": str(writer.jsonl_path)}
    tracker = pipeline.tracker
    if cfg.track.smooth:
        from occpos.track.smoother import smooth_tracks

        t0 = _time.perf_counter()
        with PositionsWriter(outdir, stem="positions_smoothed") as sw:
            sw.write(smooth_tracks(tracker.histories, cfg.track.process_noise, cfg.track.standing_speed))
        outputs["positions_smoothed"] = str(sw.csv_path)
        timer.add("smooth", _time.perf_counter() - t0)
    if cfg.output.map:
        from occpos.viz.floor_map import write_map

        t0 = _time.perf_counter()
        outputs["map"] = str(write_map(outdir / "map.png", all_rows, [camera], landmarks,
                                       title=f"occpos track {camera.name}"))
        timer.add("map", _time.perf_counter() - t0)
    if video is not None:
        outputs["video"] = str(video.path)
    if kp_writer is not None:
        outputs["keypoints"] = str(outdir / "keypoints.jsonl")

    summary = {
        "format": "occpos-track-summary/1",
        "interrupted": interrupted,
        "error": error,
        "command": job.argv or None,
        "camera": {"file": str(job.camera), "name": camera.name, "image_size": list(camera.image_size),
                   "height_m": camera.height},
        "input": {"source": source_info or None, "keypoints": str(job.keypoints) if job.keypoints else None,
                  "keypoint_lines_skipped": kp_stats.skipped,
                  "pose_model": pose.info().get("path") if pose is not None else None,
                  "pose_model_sha256": pose.sha256 if pose is not None else None,
                  "pose_roi": list(roi) if roi else None},
        "method": pipeline.method,
        "frames": {"processed": frames, "first": first_frame, "last": last_frame,
                   "dropped": source.stats.dropped if source is not None else 0,
                   "source_stats": dataclasses.asdict(source.stats) if source is not None else None},
        "tracks": tracker.summaries(),
        "rows": writer.rows,
        "estimates": pipeline.n_estimates, "reestimates": pipeline.n_reestimates,
        "timings_s": {k: round(v, 4) for k, v in timer.total.items()},
        "timings_ms_per_frame": {k: round(1000 * v / max(frames, 1), 3) for k, v in timer.total.items()},
        "fps": round(frames / loop_s, 3) if loop_s > 0 else None,
        "wall_s": round(_time.perf_counter() - t_start, 3),
        "outputs": outputs,
        "publish": ({"url": job.publish, "sent": getattr(publisher, "sent", None),
                     "dropped": getattr(publisher, "dropped", None)} if publisher is not None else None),
        "config": cfg.to_dict(),
        "versions": _versions(),
    }
    _write_json(outdir / "summary.json", summary)
    if pending is not None:
        raise pending
    if interrupted:
        raise KeyboardInterrupt
    return summary


def _pose_roi(cfg: Any, camera: Any) -> tuple[int, int, int, int] | None:
    """The pose stage's region of interest from ``pose.roi`` or ``pose.floor_area`` (None = whole frame)."""
    if cfg.pose.roi:
        from occpos.pose.roi import parse_roi

        return parse_roi(cfg.pose.roi, "pose.roi")
    area = getattr(cfg.pose, "floor_area", [])
    if area:
        from occpos.pose.roi import auto_roi

        return auto_roi(camera, tuple(area), max_height=cfg.pose.roi_max_height, margin_px=cfg.pose.roi_margin)
    return None


def _frames(job: TrackJob, source: Any, kp_stats: Any, size: tuple[int, int] | None = None) -> Iterator[tuple]:
    """Yield (FrameKeypoints | None, image | None, index, time).

    Keypoints mode: the file's frames; with a SOURCE as well, the video frame of the same index is attached (for
    the annotated video). Source mode: (None, image, index, time) for the pose stage.
    """
    if job.keypoints is None:
        for fr in source:
            yield None, fr.image, fr.index, fr.time
        return
    frames = iter(source) if source is not None else None
    cur = None
    for fk in _keypoint_frames(job, kp_stats, size):
        image = None
        if frames is not None:
            while cur is None or cur.index < fk.frame:
                cur = next(frames, None)
                if cur is None:
                    frames = None
                    break
            if cur is not None and cur.index == fk.frame:
                image = cur.image
        yield fk, image, fk.frame, fk.time
