"""The main job behind ``occpos track``: frames or a keypoints file -> tracked floor positions and all outputs.

``run_track(job)`` is four steps: :func:`resolve` (config overrides, checks, camera and body; nothing opened),
:func:`open_inputs` (frame source, pose model, region of interest), :func:`run_loop` (per frame: pose or keypoints
-> :class:`~occpos.track.stage.CameraStage` -> every sink) and :func:`summarise` (summary.json).

Outputs in OUTDIR: ``positions.csv`` + ``positions.jsonl`` (flushed per frame), ``summary.json`` (written at
the end, also after Ctrl-C / SIGTERM, then marked ``interrupted``; temp file + rename), and on request
``positions_smoothed.csv/.jsonl`` (RTS, after the run), ``annotated.avi`` (MJPG, frame by frame), ``map.png``
and ``keypoints.jsonl`` (the pose stage's output). Every resource (source, pose threads, files, MQTT) is
closed on every path by one :class:`contextlib.ExitStack`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import platform
import sys
import time as _time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from occpos.app.live import CameraStatus, LatencyRecorder, LiveConsumer, LiveSink
from occpos.app.pacing import paced
from occpos.app.pipeline import StageThread, ThreadedSink
from occpos.app.sinks import (
    JobFrame,
    KeypointsSink,
    MapSink,
    PositionsSink,
    PublishSink,
    Sink,
    SmoothedSink,
    VideoSink,
    whole_frame,
)
from occpos.app.zone_live import ZoneOptions, check_zone_options, open_zone_live
from occpos.atomic import check_output_dir
from occpos.camera.model import FLOOR_MISS_CAUSES, Camera
from occpos.config import Config, check_config, load_config
from occpos.errors import EXIT_INTERRUPTED, EXIT_USAGE, InputError, OccposError, SourceError
from occpos.estimate.body import BodyModel, default_convention
from occpos.estimate.expected_sigma import expected_sigma_map, format_sigma_table
from occpos.jsonio import write_json
from occpos.pose.formats import iter_any_keypoints
from occpos.pose.keypoints import FrameKeypoints, ReadStats
from occpos.pose.roi import auto_roi, parse_roi
from occpos.progress import Progress
from occpos.sources import open_source
from occpos.track.stage import METHODS, CameraStage
from occpos.viz.floor_map import load_landmarks

_SIGMA_POINTS = 100  # floor cells of the start's expected-sigma table (keeps it under ~1 s: measured in the report)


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
    overwrite: bool = False             # replace an earlier run's results in outdir (else refused)
    zones: Path | None = None           # --zones Z.yaml: live safety zones (occpos.app.zone_live)
    opcua: str | None = None            # --opcua opc.tcp://HOST:PORT: zone states on an OPC UA server
    modbus: str | None = None           # --modbus HOST:PORT: zone states on a Modbus TCP server
    zone_broker: str | None = None      # --zone-broker mqtt://HOST:PORT (default: --publish's broker)
    web: str | None = None              # --web HOST:PORT: serve the live console (occpos.app.web) while running
    realtime: bool = False              # --realtime: pace the input by its frame times (occpos.app.pacing)


# every file the job may write in OUTDIR: a folder holding any of them is refused without --overwrite
OUTPUT_NAMES = ("positions.csv", "positions.jsonl", "summary.json", "positions_smoothed.csv",
                "positions_smoothed.jsonl", "keypoints.jsonl", "annotated.avi", "map.png", "events.jsonl",
                "zone_states.csv")
FLOOR_CHECK_FRAMES = 10  # frames with keypoints looked at before deciding whether the rays reach the floor
FLOOR_MISS_WARN = 0.95   # share of keypoint rays missing the floor that means "almost every" (a wrong convention)


@dataclass
class FloorCheck:
    """Counts the keypoint rays of the first frames that miss the floor (z = 0) in front of the camera, and warns
    once when almost all do: the camera file is in another convention (:data:`FLOOR_MISS_CAUSES`)."""

    frames: int = 0
    rays: int = 0
    missed: int = 0
    warning: str | None = None

    def observe(self, fk: FrameKeypoints, camera: Camera) -> None:
        if self.frames >= FLOOR_CHECK_FRAMES or not fk.people:
            return
        kp = np.concatenate([p.keypoints for p in fk.people])  # (17 P, 3) px, px, confidence
        uv = kp[kp[:, 2] > 0, :2]
        self.frames += 1
        self.rays += len(uv)
        self.missed += int(np.isnan(camera.backproject(uv, 0.0)[:, 0]).sum()) if len(uv) else 0
        if self.frames == FLOOR_CHECK_FRAMES and self.rays and self.missed >= FLOOR_MISS_WARN * self.rays:
            self.warning = (f"{self.missed} of {self.rays} keypoint rays in the first {self.frames} frames miss the "
                            f"floor in front of camera {camera.name}: check the camera file for {FLOOR_MISS_CAUSES}")
            print(f"occpos: warning: {self.warning}", file=sys.stderr)


@dataclass
class Resolved:
    """The job with its config (CLI overrides applied), camera, body and landmarks loaded and checked."""

    job: TrackJob
    cfg: Config
    camera: Camera
    body: BodyModel | None
    landmarks: list[tuple[str, float, float]]


@dataclass
class Inputs:
    """The opened inputs: frame source and/or keypoints, the pose model (None with --keypoints), its ROI."""

    camera: Camera                      # checked against the source's frame size (K rescaled with --rescale)
    source: Any = None                  # occpos.sources.FrameSource
    pose: Any = None                    # PoseModel or AdaptivePoseRunner
    roi: tuple[int, int, int, int] | None = None
    kp_stats: ReadStats = field(default_factory=ReadStats)
    total: int | None = None            # frames expected (progress bar)
    source_info: dict | None = None     # the source's spec, name, size px, fps, frame count (summary.json)
    latency: LatencyRecorder = field(default_factory=LatencyRecorder)  # capture -> row written (s)
    zones: Any = None                   # the live zone consumer (occpos.app.zone_live.ZoneLive) with --zones


@dataclass
class LoopStats:
    """What the frame loop counted."""

    frames: int = 0
    first: int | None = None
    last: int | None = None
    interrupted: bool = False
    error: OccposError | None = None
    timings: dict[str, float] = field(default_factory=dict)
    pose_timings: dict[str, float] = field(default_factory=dict)  # the pose thread's, merged at the end
    loop_s: float = 0.0
    floor: FloorCheck = field(default_factory=FloorCheck)

    def add(self, stage: str, dt: float) -> None:
        self.timings[stage] = self.timings.get(stage, 0.0) + dt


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
    """summary.json by the one JSON writer (:mod:`occpos.jsonio`: NaN/inf as null, paths as strings, other
    objects TypeError)."""
    write_json(path, data)


# ---------------------------------------------------------------------------------------------- 1. resolve
def _apply_overrides(job: TrackJob, cfg: Config) -> None:
    """The CLI options that override config values (None = keep the config's)."""
    if job.smooth is not None:
        cfg.track.smooth = job.smooth
    if job.video is not None:
        cfg.output.video = job.video
    if job.map is not None:
        cfg.output.map = job.map
    if job.method is not None:
        if job.method not in METHODS:
            raise OccposError(f"--method: expected wmean, lsq, box or ankles, got {job.method!r}", EXIT_USAGE)
        if job.method in ("wmean", "lsq"):
            cfg.estimate.method = job.method


def resolve(job: TrackJob) -> Resolved:
    """Config, camera, body and landmarks loaded and every option checked; nothing is opened yet."""
    cfg = load_config(job.config)
    _apply_overrides(job, cfg)
    check_config(cfg, "command line")  # the overrides obey the schema's ranges too
    if job.max_frames is not None and job.max_frames < 1:
        raise OccposError(f"--max-frames: expected a positive number of frames, got {job.max_frames}", EXIT_USAGE)
    if job.source is None and job.keypoints is None:
        raise OccposError("give a SOURCE (video, folder, webcam, rtsp:// URL) or --keypoints KP.jsonl "
                          "(or an OpenPose JSON folder / COCO results JSON)", EXIT_USAGE)
    camera = Camera.load(job.camera)
    if not camera.has_pose:
        raise InputError(f"{job.camera}: camera has no extrinsics (rvec/tvec); run 'occpos calibrate extrinsics'")
    body = (BodyModel.load(job.body) if job.body is not None
            else BodyModel.default(default_convention(job.keypoints, runs_pose_model=job.keypoints is None,
                                                      choice=cfg.estimate.body_default)))
    landmarks = []
    if job.landmarks is not None:
        landmarks = load_landmarks(job.landmarks)
    if job.keypoints is not None and not Path(job.keypoints).exists():
        raise InputError(f"{job.keypoints}: keypoints file or folder not found")
    if job.zones is not None:
        check_zone_options(zone_options(job), cfg)
    check_output_dir(job.outdir, OUTPUT_NAMES, overwrite=job.overwrite)  # last: every input checked first
    return Resolved(job, cfg, camera, body, landmarks)


# ---------------------------------------------------------------------------------------------- 2. inputs
def pose_roi(cfg: Config, camera: Camera) -> tuple[int, int, int, int] | None:
    """The pose stage's region of interest from ``pose.roi`` or ``pose.floor_area`` (None = whole frame)."""
    if cfg.pose.roi:
        return parse_roi(cfg.pose.roi, "pose.roi")
    if cfg.pose.floor_area:
        return auto_roi(camera, tuple(cfg.pose.floor_area), max_height=cfg.pose.roi_max_height,
                        margin_px=cfg.pose.roi_margin)
    return None


def _pose_model(cfg: Config) -> Any:
    """The pose model of the config, run down to ``track.low_score`` so partly hidden people reach the tracker's
    second pass; ``pose.adaptive = N >= 1``: full passes every N frames, crops around known people in between."""
    from occpos.pose.adaptive import maybe_adaptive  # onnxruntime: only when the pose model runs
    from occpos.pose.model import PoseModel

    pose_cfg = dataclasses.replace(cfg.pose, conf=min(cfg.pose.conf, cfg.track.low_score))
    return maybe_adaptive(PoseModel.from_config(pose_cfg), pose_cfg)


def _frames_expected(job: TrackJob, source: Any) -> int | None:
    """Frames the progress bar expects: --max-frames, capped by the video's frame count or the JSONL's lines."""
    total = job.max_frames
    n_avail = source.frame_count if (source is not None and job.keypoints is None) else None
    if job.keypoints is not None and Path(job.keypoints).is_file() and Path(job.keypoints).suffix == ".jsonl":
        with open(job.keypoints, "rb") as fh:  # one line per frame (cheap next to parsing)
            n_avail = sum(1 for line in fh if line.strip())
    if n_avail:
        total = min(total, n_avail) if total else n_avail
    return total


def open_inputs(r: Resolved, stack: contextlib.ExitStack) -> Inputs:
    """Open the frame source (closed by ``stack`` on every path) and the pose model; check the frame size."""
    job, cfg = r.job, r.cfg
    inputs = Inputs(camera=r.camera)
    if job.source is not None:
        inputs.source = open_source(job.source, queue_size=cfg.pose.queue_size, fps=job.fps,
                                    live_queue_size=cfg.pose.live_queue_size)
        stack.callback(inputs.source.close)
        src = inputs.source
        inputs.source_info = {"spec": str(job.source), "name": src.name, "size": list(src.size), "fps": src.fps,
                              "frame_count": src.frame_count}
        inputs.camera = r.camera.check_size(inputs.source.size, rescale=job.rescale,
                                            source=f"frames of {job.source}")
    if job.keypoints is None:
        inputs.pose = _pose_model(cfg)
        inputs.roi = pose_roi(cfg, inputs.camera)
    inputs.total = _frames_expected(job, inputs.source)
    return inputs


@dataclass(frozen=True)
class FrameRate:
    """The frame rate a track job's times (and speeds) are based on, and where it came from.

    Attributes:
        fps: frames/s, or None when the input has no rate (times are then frame indices, as 1 frame/s).
        origin: '--fps', 'video header', 'stream', 'keypoints times' or 'none'.
        text: the one line ``occpos track`` prints on stderr.
    """

    fps: float | None
    origin: str
    text: str


_RATE_LINES = 200  # keypoints JSONL lines read for the rate of their times (a fraction of a second)


def _header_fps(source: str | None) -> float | None:
    """The frame rate a video file's header states (None: not a file, or none stated)."""
    if source is None or not Path(source).is_file():
        return None
    import cv2

    cap = cv2.VideoCapture(str(source))
    try:
        fps = float(cap.get(cv2.CAP_PROP_FPS)) if cap.isOpened() else 0.0
    finally:
        cap.release()
    return fps if np.isfinite(fps) and 0 < fps < 1000 else None


def _keypoints_times_fps(path: Path) -> float | None:
    """frames/s of an occpos keypoints JSONL's own times (first frames: (last - first frame) / (last - first time)),
    None for other formats or without two distinct times."""
    import json

    from occpos.pose.formats import detect_format

    pairs = []
    try:
        if detect_format(path) != "occpos-jsonl":
            return None
        with open(path, "rb") as fh:
            for raw in fh:
                with contextlib.suppress(ValueError, TypeError, KeyError, IndexError, AttributeError):
                    obj = json.loads(raw)
                    pairs.append((float(obj["frame"]), float(obj["time"])))
                if len(pairs) >= _RATE_LINES:
                    break
    except (OSError, OccposError):  # unreadable: the keypoints reader reports it, with the line
        return None
    if len(pairs) < 2 or not pairs[-1][1] > pairs[0][1]:
        return None
    fps = (pairs[-1][0] - pairs[0][0]) / (pairs[-1][1] - pairs[0][1])
    return fps if np.isfinite(fps) and fps > 0 else None


def _fmt(fps: float) -> str:
    return f"{fps:.3g}"


def frame_rate(job: TrackJob, inputs: Inputs) -> FrameRate:
    """Which frame rate the job's times use and where it came from (:class:`FrameRate`): an occpos keypoints file's
    own times, else ``--fps``, else the video header / stream (the source's rate), else none."""
    if job.keypoints is not None:
        fps = _keypoints_times_fps(Path(job.keypoints))
        if fps is not None:
            differs = job.fps is not None and abs(job.fps - fps) > 1e-3 * fps
            ignored = f" (--fps {job.fps:.3g} is not used for times)" if differs else ""
            return FrameRate(fps, "keypoints times", f"{_fmt(fps)} frames/s from the times in {job.keypoints}"
                             + ignored)
        if job.fps:
            return FrameRate(job.fps, "--fps", f"{_fmt(job.fps)} frames/s from --fps (times = frame / fps)")
        return FrameRate(None, "none", f"no frame rate: {job.keypoints} has no times and --fps was not given; "
                         "times are frame indices (give --fps)")
    if job.fps:
        header = _header_fps(job.source)
        said = f" (the video header says {_fmt(header)})" if header and abs(header - job.fps) > 1e-6 else ""
        return FrameRate(job.fps, "--fps", f"{_fmt(job.fps)} frames/s from --fps{said}")
    src = inputs.source
    if src is not None and src.fps:
        kind = "video header" if _header_fps(job.source) else "stream"
        return FrameRate(float(src.fps), kind, f"{_fmt(src.fps)} frames/s from the {kind} of {src.name} "
                         "(pass --fps if the recording's real rate differs)")
    return FrameRate(None, "none", f"no frame rate: {job.source} states none and --fps was not given; "
                     "times are frame indices (give --fps)")


def print_frame_rate(job: TrackJob, inputs: Inputs) -> FrameRate:
    """Print the job's frame rate and its origin on stderr, once, before the first frame (not with ``--quiet``,
    like the expected-sigma table: scripts get one line per error)."""
    rate = frame_rate(job, inputs)
    if job.progress:
        print(f"occpos: frame rate {rate.text}", file=sys.stderr, flush=True)
    return rate


def print_expected_sigma(r: Resolved, camera: Camera) -> None:
    """The expected-sigma table and its warning (:mod:`occpos.estimate.expected_sigma`) on stderr, once, for the
    height-dependent methods (wmean, lsq); a coarser grid than ``camera show`` (<= 100 cells) keeps the start
    fast. Not with ``--quiet`` (scripts; ``occpos camera show`` prints the same table)."""
    if r.job.method in ("box", "ankles") or not r.job.progress:
        return
    smap = expected_sigma_map(camera, r.body, r.cfg.estimate, r.cfg.height.default, r.cfg.height.default_sigma,
                              max_points=_SIGMA_POINTS)
    print(format_sigma_table(smap), file=sys.stderr, flush=True)


def camera_status(inputs: Inputs) -> list[CameraStatus]:
    """The job's one camera's health now (its live source's drop and reconnect counts)."""
    st = inputs.source.stats if inputs.source is not None else None
    if st is None:
        return [CameraStatus(name=inputs.camera.name)]
    return [CameraStatus(name=inputs.camera.name, dropped=st.dropped, reconnects=st.reconnects)]


def _live_consumers(r: Resolved, inputs: Inputs, outdir: Path, stack: contextlib.ExitStack) -> list[LiveConsumer]:
    """The live consumers the job asked for (:mod:`occpos.app.live`), in order: zones first, so that the web
    console and the PLC outputs see the zone states of the same frame."""
    consumers: list[LiveConsumer] = []
    if r.job.zones is not None:  # first: the console and PLC outputs see this frame's zone states
        inputs.zones = open_zone_live(zone_options(r.job), outdir, r.cfg, cameras=[inputs.camera],
                                      latency=inputs.latency)
        stack.callback(inputs.zones.close)  # also when a later sink fails to open (idempotent)
        consumers.append(inputs.zones)
    if r.job.web is not None:  # last: it shows what the consumers before it decided on the same frame
        from occpos.app.web.launch import open_console

        console = open_console(r.job.web, r.cfg.web, [inputs.camera], zones=inputs.zones,
                               broker=r.job.publish or "none")
        stack.callback(console.close)
        consumers.append(console)
    return consumers


def zone_options(job: TrackJob) -> ZoneOptions:
    """--zones and its outputs; the zone MQTT output goes to --zone-broker, else to --publish's broker."""
    assert job.zones is not None
    return ZoneOptions(zones=job.zones, opcua=job.opcua, modbus=job.modbus,
                       mqtt_url=job.zone_broker or job.publish)


def _sinks(r: Resolved, inputs: Inputs, stage: CameraStage, outdir: Path,
           stack: contextlib.ExitStack) -> tuple[PositionsSink, list[Sink]]:
    """Every output the job asked for, each entered into ``stack`` (closed on every path, in reverse order)."""
    cfg = r.cfg
    positions = stack.enter_context(PositionsSink(outdir, latency=inputs.latency))
    sinks: list[Sink] = [positions]
    if cfg.output.map:
        sinks.append(MapSink(outdir / "map.png", r.landmarks, title=f"occpos track {inputs.camera.name}"))
    if cfg.track.smooth:
        sinks.append(SmoothedSink(outdir, stage.tracker, cfg.track))
    if inputs.pose is not None and cfg.output.keypoints:
        sinks.append(KeypointsSink(outdir / "keypoints.jsonl"))
    if r.job.publish:
        try:
            sinks.append(PublishSink(r.job.publish, inputs.camera.name, cfg.mqtt, latency=LatencyRecorder()))
        except ImportError as exc:
            raise SourceError(f"--publish: MQTT publishing is not available ({exc})") from None
    if cfg.output.video:
        fps = (inputs.source.fps if inputs.source is not None else None) or r.job.fps
        video: Sink = VideoSink(outdir / "annotated.avi", fps or 10.0)
        sinks.append(ThreadedSink(video) if cfg.pose.overlap and inputs.pose is not None else video)
    consumers = _live_consumers(r, inputs, outdir, stack)
    if consumers:
        sinks.append(LiveSink(consumers, status=lambda: camera_status(inputs)))
    for s in sinks[1:]:
        stack.enter_context(s)  # type: ignore[arg-type]  # every sink is a SinkBase
    return positions, sinks


# ---------------------------------------------------------------------------------------------- 3. loop
@dataclass
class FrameItem:
    """One frame on its way to the camera stage: its keypoints (read from a file, or detected in this run), the
    image where the job has one, and its capture time (wall clock s, epoch: a live source's receive time, a
    file's read time; NaN where unknown)."""

    keypoints: FrameKeypoints
    image: np.ndarray | None
    capture_time: float
    detected: bool


def _keypoint_items(job: TrackJob, inputs: Inputs) -> Iterator[FrameItem]:
    """Keypoints mode: the file's frames (occpos JSONL streamed, an OpenPose JSON folder/file or a COCO results
    JSON, with the camera's image size where the format has none and times = frame / --fps), stamped with their
    read time; with a SOURCE as well, the video frame of the same index is attached (for the annotated video)."""
    assert job.keypoints is not None
    source = inputs.source
    frames = iter(source) if source is not None else None
    cur = None
    w, h = inputs.camera.image_size
    kps: Iterator[FrameKeypoints] = iter_any_keypoints(job.keypoints, size=(int(w), int(h)), fps=job.fps,
                                                       stats=inputs.kp_stats)
    if job.realtime:  # --realtime: at the file's frame times; the capture time is stamped after the wait
        kps = paced(kps, lambda fk: fk.time)
    for fk in kps:
        captured = _time.time()
        image = None
        if frames is not None:
            while cur is None or cur.index < fk.frame:
                cur = next(frames, None)
                if cur is None:
                    frames = None
                    break
            if cur is not None and cur.index == fk.frame:
                image = cur.image
        yield FrameItem(fk, image, captured, False)


def _pose_step(inputs: Inputs, timings: dict[str, float]) -> Any:
    """The pose stage as a function of one source frame (``timings['pose']`` accumulates its seconds)."""
    def step(fr: Any) -> FrameItem:
        t1 = _time.perf_counter()
        fk = inputs.pose.frame_keypoints(fr.image, frame=fr.index, time_s=fr.time, source=inputs.source.name,
                                         roi=inputs.roi)
        timings["pose"] = timings.get("pose", 0.0) + _time.perf_counter() - t1
        return FrameItem(fk, fr.image, fr.capture_time, True)
    return step


def _timed(items: Any, timings: dict[str, float], key: str) -> Iterator[Any]:
    """``items`` with the seconds spent waiting for each accumulated in ``timings[key]``."""
    it = iter(items)
    while True:
        t0 = _time.perf_counter()
        item = next(it, None)
        timings[key] = timings.get(key, 0.0) + _time.perf_counter() - t0
        if item is None:
            return
        yield item


def _paced_source(source: Any) -> Iterator[Any]:
    """--realtime with a recorded SOURCE: its frames at their times (:func:`~occpos.app.pacing.paced`), each
    re-stamped with the wall clock after the wait (the moment it is "captured" in the replay)."""
    for fr in paced(source, lambda fr: fr.time):
        yield dataclasses.replace(fr, capture_time=_time.time())


def _items(job: TrackJob, inputs: Inputs, cfg: Config, stats: LoopStats, stack: contextlib.ExitStack
           ) -> Iterator[FrameItem]:
    """The frames with keypoints, in order. From a SOURCE with ``pose.overlap`` the pose model runs in its own
    thread (:class:`~occpos.app.pipeline.StageThread`, closed by ``stack``), overlapped with decoding (the
    source's thread) and with the camera stage and sinks (this thread); timings 'read' (waiting for decoded
    frames), 'pose' and, overlapped, 'wait' (this thread waiting for the pose stage)."""
    if job.keypoints is not None:
        return _timed(_keypoint_items(job, inputs), stats.timings, "read")
    frames = _timed(_paced_source(inputs.source) if job.realtime else inputs.source, stats.pose_timings, "read")
    step = _pose_step(inputs, stats.pose_timings)
    if not cfg.pose.overlap:
        return (step(fr) for fr in frames)
    stage = stack.enter_context(StageThread(frames, step, maxsize=2, name="occpos-pose",
                                            unblock=inputs.source.close))
    return _timed(stage, stats.timings, "wait")


def _one_frame(item: FrameItem, stage: CameraStage, sinks: list[Sink], stats: LoopStats) -> int:
    """The camera stage and every sink for one frame; returns the number of rows."""
    fk = item.keypoints
    res = stage.process(fk)
    stats.floor.observe(fk, stage.camera)
    captured = item.capture_time if np.isfinite(item.capture_time) else None
    jf = JobFrame(fk, res, stage.camera, item.image, item.detected, capture_time=captured)
    with whole_frame():  # Ctrl-C / SIGTERM wait until every sink has the frame and the counts say so
        for s in sinks:
            t0 = _time.perf_counter()
            s.write(jf)
            stats.add(s.stage, _time.perf_counter() - t0)
        stats.frames += 1
        stats.first = fk.frame if stats.first is None else stats.first
        stats.last = fk.frame
    return len(res.rows)


def run_loop(job: TrackJob, inputs: Inputs, stage: CameraStage, sinks: list[Sink], cfg: Config | None = None
             ) -> LoopStats:
    """Every frame through the stage and the sinks, until the input ends, --max-frames, an input error or
    Ctrl-C (both recorded in the stats: the outputs so far stay valid). The pose thread (if any) is stopped
    before this returns."""
    stats = LoopStats()
    t_loop = _time.perf_counter()
    try:
        with contextlib.ExitStack() as threads, \
                Progress("tracking", total=inputs.total, unit="frames", enabled=job.progress) as bar:
            for item in _items(job, inputs, cfg or Config(), stats, threads):
                n_rows = _one_frame(item, stage, sinks, stats)
                el = _time.perf_counter() - t_loop
                bar.advance(fps=f"{stats.frames / max(el, 1e-9):.1f}", tracks=n_rows)
                if job.max_frames is not None and stats.frames >= job.max_frames:
                    break
    except KeyboardInterrupt:
        stats.interrupted = True
    except OccposError as exc:  # e.g. a malformed keypoints line: outputs so far stay valid, summary says why
        stats.error = exc
    stats.loop_s = _time.perf_counter() - t_loop
    for k, v in stats.pose_timings.items():
        stats.add(k, v)
    return stats


# ---------------------------------------------------------------------------------------------- 4. summary
def _source_warning(source: Any) -> str | None:
    """What the source warned about (truncated images skipped, a video shorter than its header), for summary.json."""
    if source is None:
        return None
    st = source.stats
    if st.corrupt:
        return f"{st.corrupt} truncated image(s) skipped: {', '.join(st.corrupt_files)}"
    if st.truncated:
        return f"{source.name}: video ended after {st.read} of the {source.frame_count} frames its header announces"
    return None


def summarise(r: Resolved, inputs: Inputs, stage: CameraStage, positions: PositionsSink, sinks: list[Sink],
              stats: LoopStats, wall_s: float) -> dict:
    """summary.json's content (the sinks are closed: their outputs are final)."""
    job, source, pose, frames = r.job, inputs.source, inputs.pose, stats.frames
    timings = dict(stats.timings)
    for k in ("estimate", "track"):
        timings[k] = timings.get(k, 0.0) + stage.timings[k]
    outputs: dict[str, str] = {}
    for s in sinks:
        outputs.update(s.outputs())
    publish = next((s.counts() for s in sinks if isinstance(s, PublishSink)), None)
    return {
        "format": "occpos-track-summary/1",
        "interrupted": stats.interrupted,
        "error": str(stats.error) if stats.error is not None else None,
        "command": job.argv or None,
        "camera": {"file": str(job.camera), "name": stage.camera.name, "image_size": list(stage.camera.image_size),
                   "height_m": stage.camera.height},
        "input": {"source": inputs.source_info, "keypoints": str(job.keypoints) if job.keypoints else None,
                  "keypoint_lines_skipped": inputs.kp_stats.skipped,
                  "keypoint_confidences_clipped": inputs.kp_stats.clipped,
                  "pose_model": pose.info().get("path") if pose is not None else None,
                  "pose_model_sha256": pose.sha256 if pose is not None else None,
                  "pose_roi": list(inputs.roi) if inputs.roi else None},
        "method": stage.method,
        "warnings": [w for w in (stats.floor.warning, _source_warning(source)) if w],
        "frames": {"processed": frames, "first": stats.first, "last": stats.last,
                   "dropped": source.stats.dropped if source is not None else 0,
                   "corrupt": source.stats.corrupt if source is not None else 0,
                   "source_stats": dataclasses.asdict(source.stats) if source is not None else None},
        "tracks": stage.tracker.summaries(),
        "rows": positions.rows,
        "estimates": stage.n_estimates, "reestimates": stage.n_reestimates,
        "timings_s": {k: round(v, 4) for k, v in timings.items()},
        "timings_ms_per_frame": {k: round(1000 * v / max(frames, 1), 3) for k, v in timings.items()},
        "fps": round(frames / stats.loop_s, 3) if stats.loop_s > 0 else None,
        "latency_ms": inputs.latency.summary_ms(),
        "latency_trend_ms": positions.trend.summary_ms(),
        "overlap": bool(r.cfg.pose.overlap and pose is not None),
        "wall_s": round(wall_s, 3),
        "outputs": outputs,
        "publish": publish,
        "config": r.cfg.to_dict(),
        "versions": _versions(),
    }


def run_track(job: TrackJob) -> dict:
    """Run the job; returns the summary (also written to OUTDIR/summary.json). After Ctrl-C / SIGTERM every output
    is closed, the summary is written with ``interrupted: true`` and an OccposError with exit code 130 says what
    was written (not KeyboardInterrupt: typer would turn that into a silent exit 130)."""
    t_start = _time.perf_counter()
    r = resolve(job)
    outdir = Path(job.outdir)
    with contextlib.ExitStack() as stack:
        inputs = open_inputs(r, stack)
        print_frame_rate(job, inputs)
        print_expected_sigma(r, inputs.camera)
        frames_name = (f"frames of {job.source}" if job.keypoints is None
                       else f"keypoints frames in {job.keypoints}")
        stage = CameraStage(inputs.camera, r.body, r.cfg, method=job.method, rescale=job.rescale,
                            frames_name=frames_name)
        outdir.mkdir(parents=True, exist_ok=True)
        positions, sinks = _sinks(r, inputs, stage, outdir, stack)
        stats = run_loop(job, inputs, stage, sinks, r.cfg)
        if stats.error is not None and inputs.zones is not None:  # before the job exits with its error
            cause = ("source" if isinstance(stats.error, SourceError)
                     else "backend" if inputs.pose is not None else "input")
            inputs.zones.fault_all(f"{cause}: {stats.error}")
    summary = summarise(r, inputs, stage, positions, sinks, stats, _time.perf_counter() - t_start)
    _write_json(outdir / "summary.json", summary)
    if stats.error is not None:
        raise stats.error
    if stats.interrupted:
        raise OccposError(f"{stats.frames} frames (last {stats.last}), wrote "
                          f"{', '.join(sorted({v for k, v in summary['outputs'].items() if k != 'web_console'}))} and "
                          f"{outdir / 'summary.json'}",
                          EXIT_INTERRUPTED)
    _check_published(summary["publish"])
    return summary


def _check_published(counts: dict | None) -> None:
    """--publish: every message must have reached the broker, else a SourceError (exit 4) after the summary."""
    if counts is not None and (counts["undelivered"] or counts["dropped"]):
        raise SourceError(f"--publish {counts['url']}: {counts['undelivered'] + counts['dropped']} of "
                          f"{counts['sent'] + counts['dropped']} messages were not delivered to the broker "
                          f"(summary.json publish)")
