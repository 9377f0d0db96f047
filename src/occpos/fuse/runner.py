"""Runners of ``occpos fuse`` (offline, files) and ``occpos aggregate`` (live, MQTT).

Both write into OUTDIR:

- ``positions.csv`` / ``positions.jsonl``: the fused tracks, exactly as ``occpos track`` writes them, plus a
  ``cameras`` column (contributing cameras, ';'-separated; empty on predicted rows);
- ``fused.jsonl``: one line per time window with the fused per-person estimates before tracking
  (``{"frame", "time", "cameras": [...], "people": [{"xy", "cov", "height", "method", "cameras"}]}``);
- ``summary.json``: counters (messages used / obsolete / late / duplicate, malformed, stale cameras, timing),
  written at the end (temp file + rename).
"""

from __future__ import annotations

import heapq
import json
import logging
import math
import time
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

import numpy as np

from occpos.atomic import write_text_atomic
from occpos.camera.model import Camera
from occpos.errors import InputError, SourceError
from occpos.fuse.engine import FusedFrame, FusionEngine
from occpos.fuse.messages import CameraMessage, MessageError, decode_estimates, encode_estimates, encode_tracks
from occpos.jsonable import jsonable

log = logging.getLogger("occpos.fuse")

EXTRA_COLUMNS = ("cameras",)
_LOG_FIRST_ERRORS = 10   # malformed messages logged one by one, then every 100th (logs stay readable)


def write_json_atomic(path: Path, obj: Any) -> None:
    """summary.json: NumPy values as numbers/lists, NaN written as NaN, any other object as ``str(o)``."""
    write_text_atomic(path, json.dumps(jsonable(obj, unknown="str"), indent=2, sort_keys=True) + "\n")


class FusedOutput:
    """positions.csv/jsonl (via the tracker's PositionsWriter) + fused.jsonl, flushed per window."""

    def __init__(self, outdir: Path) -> None:
        from occpos.track.output import PositionsWriter

        self.outdir = Path(outdir)
        self.writer = PositionsWriter(self.outdir, extra_columns=EXTRA_COLUMNS)
        self._fused: IO[str] = open(self.outdir / "fused.jsonl", "w", encoding="utf-8")  # noqa: SIM115
        self.rows = 0

    def write(self, ff: FusedFrame) -> None:
        self.write_many([ff])

    def write_many(self, frames: list[FusedFrame]) -> None:
        """Append the frames (in order) to every file, flushing once (the live aggregator writes what one batch
        of messages closed; the files are the same as with one write per frame)."""
        if not frames:
            return
        rows = [r for ff in frames for r in ff.rows]
        self.writer.write(rows)
        self.rows += len(rows)
        lines = []
        for ff in frames:
            rec = {"frame": ff.macro.index, "time": round(ff.macro.time, 6), "cameras": ff.macro.cameras,
                   "people": [{"xy": [round(float(e.xy[0]), 4), round(float(e.xy[1]), 4)],
                               "cov": [float(f"{e.cov[0, 0]:.6g}"), float(f"{e.cov[0, 1]:.6g}"),
                                       float(f"{e.cov[1, 1]:.6g}")],
                               "height": round(float(e.height), 4) if math.isfinite(e.height) else None,
                               "method": e.method, "cameras": e.extra.get("cameras", e.camera)} for e in ff.fused]}
            lines.append(json.dumps(rec, separators=(",", ":")) + "\n")
        self._fused.write("".join(lines))
        self._fused.flush()

    def close(self) -> None:
        self.writer.close()
        self._fused.close()


# ---------------------------------------------------------------------- offline inputs
def track_dir_messages(folder: Path) -> tuple[str, Camera | None, Iterator[CameraMessage]]:
    """Per-frame messages from an ``occpos track`` output folder (positions.csv; the camera from camera.yaml in
    the folder or from the file named in its summary.json; else the folder name is the camera id).

    Coasting (predicted) rows are not measurements and are left out; keypoints are not available, so a
    ``fuse.joint`` run falls back to the weighted mean for these cameras.
    """
    from occpos.estimate.records import PersonEstimate
    from occpos.track.output import read_positions

    folder = Path(folder)
    csv_path = folder / "positions.csv"
    if not csv_path.is_file():
        raise InputError(f"{folder}: not an 'occpos track' output folder (no positions.csv)")
    camera = None
    for name in ("camera.yaml", "camera.toml", "camera.xml"):
        if (folder / name).is_file():
            camera = Camera.load(folder / name)
            break
    cam_name = camera.name if camera is not None else folder.name
    summary = folder / "summary.json"
    if camera is None and summary.is_file():  # `occpos track` records its camera file and name there
        try:
            info = json.loads(summary.read_text()).get("camera") or {}
        except (OSError, json.JSONDecodeError, AttributeError):
            info = {}
        if isinstance(info, dict):
            cam_name = str(info.get("name") or cam_name)
            if info.get("file") and Path(info["file"]).is_file():
                camera = Camera.load(info["file"])
                cam_name = camera.name
    rows = read_positions(csv_path)

    def gen() -> Iterator[CameraMessage]:
        by_frame: dict[int, list[dict]] = {}
        times: dict[int, float] = {}
        for r in rows:
            by_frame.setdefault(r["frame"], [])
            times.setdefault(r["frame"], float(r["time"]))
            if not r.get("predicted", False):
                by_frame[r["frame"]].append(r)
        for f in sorted(by_frame):
            ests = []
            for r in by_frame[f]:
                cov = np.array([[r.get("cov_xx", 0.01), r.get("cov_xy", 0.0)],
                                [r.get("cov_xy", 0.0), r.get("cov_yy", 0.01)]], float)
                if not np.all(np.isfinite(cov)) or np.linalg.det(cov) <= 0:
                    cov = np.eye(2) * 0.01  # 10 cm sigma when the file has no usable covariance
                ests.append(PersonEstimate(
                    xy=np.array([r["x"], r["y"]], float), cov=cov, keypoints=np.zeros((17, 3)),
                    z=float(r.get("z", 0.0)) if np.isfinite(r.get("z", 0.0)) else 0.0,
                    n_used=int(r.get("n_used", 0)), height=float(r.get("height", float("nan"))),
                    height_known=bool(r.get("height_known", False)), method=str(r.get("method", "track")),
                    camera=cam_name, frame=f, time=times[f], extra={"no_keypoints": True}))
            yield CameraMessage(cam_name, f, times[f], ests)

    return cam_name, camera, gen()


def _as_transmitted(msgs: Iterator[CameraMessage], keypoints: bool) -> Iterator[CameraMessage]:
    """Each message through its JSON encoding (the precision it has on the wire: 0.01 mm, 0.01 px), so that
    ``occpos fuse`` and ``occpos aggregate`` compute on identical numbers."""
    for m in msgs:
        yield decode_estimates(encode_estimates(m.camera, m.frame, m.time, m.estimates), max_bytes=1 << 62,
                               keypoints=keypoints)


def run_fuse(cameras: list[Camera], keypoints: list[Path], track_dirs: list[Path], outdir: Path, cfg: Any,
             body: Any = None, fps: float | None = None, progress: bool = True) -> dict:
    """Offline fusion of per-camera keypoints files (with their cameras) and/or track folders."""
    from occpos.fuse.node import camera_messages
    from occpos.progress import Progress

    if len(cameras) != len(keypoints):
        raise InputError(f"give one --keypoints per --camera ({len(cameras)} cameras, {len(keypoints)} "
                         "keypoints files), in the same order")
    if body is None and keypoints:
        from occpos.estimate.body import BodyModel

        body = BodyModel.default()
    streams: list[Iterator[CameraMessage]] = []
    cams: dict[str, Camera] = {}
    for cam, kp in zip(cameras, keypoints, strict=True):
        if cam.name in cams:
            raise InputError(f"camera name {cam.name!r} given twice: camera names must be unique")
        if not cam.has_pose:
            raise InputError(f"camera {cam.name}: no extrinsics (rvec/tvec); run 'occpos calibrate extrinsics'")
        cams[cam.name] = cam
        streams.append(_as_transmitted(camera_messages(cam, kp, body, cfg), keypoints=bool(cfg.fuse.joint)))
    for d in track_dirs:
        name, cam, gen = track_dir_messages(d)
        if name in cams:
            raise InputError(f"{d}: camera name {name!r} given twice: camera names must be unique")
        cams[name] = cam if cam is not None else None  # type: ignore[assignment]
        streams.append(gen)
    if len(streams) < 1:
        raise InputError("no inputs: give --camera/--keypoints pairs or --track-dir folders")
    joint_cams = {k: v for k, v in cams.items() if v is not None}
    engine = FusionEngine(cfg, joint_cams, body, fps=fps, expected=list(cams), live=False)
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    out = FusedOutput(outdir)
    t0 = time.perf_counter()
    merged = heapq.merge(*streams, key=lambda m: (m.time, m.camera))
    n = 0
    try:
        with Progress("fusing", unit="messages", enabled=progress) as bar:
            for msg in merged:
                engine.push(msg)
                for ff in engine.poll():
                    out.write(ff)
                n += 1
                bar.advance(1, windows=engine.frames)
            for ff in engine.flush():
                out.write(ff)
    finally:
        out.close()
        summary = engine.summary()
        summary.update({"messages": n, "rows": out.rows, "wall_s": time.perf_counter() - t0,
                        "inputs": {"cameras": [c.name for c in cameras], "track_dirs": [str(d) for d in track_dirs]},
                        "joint": bool(cfg.fuse.joint)})
        write_json_atomic(outdir / "summary.json", summary)
    return summary


# ---------------------------------------------------------------------- live aggregator
class Counters:
    def __init__(self) -> None:
        self.received = 0
        self.bytes = 0
        self.errors: dict[str, int] = {"malformed": 0, "oversized": 0, "version": 0}
        self.delays: dict[str, list[float]] = {}

    def error(self, kind: str, text: str, topic: str) -> None:
        self.errors[kind] = self.errors.get(kind, 0) + 1
        total = sum(self.errors.values())
        if total <= _LOG_FIRST_ERRORS or total % 100 == 0:
            log.warning("dropped %s message on %s: %s (%d dropped so far)", kind, topic, text, total)


def run_aggregator(url: str, topic: str | None, outdir: Path, cfg: Any, *, publish: str | None = None,
                   username: str | None = None, password: str | None = None, tls_ca: str | None = None,
                   fps: float | None = None, duration: float | None = None, expected: list[str] | None = None,
                   cameras: dict[str, Camera] | None = None, body: Any = None, connect_timeout: float = 10.0,
                   progress: bool = True, stop: Any = None, session: str | None = None) -> dict:
    """Subscribe, synchronise, fuse, track, write (and publish) until ``duration`` s, ``stop.is_set()`` or Ctrl-C.

    ``session``: persistent MQTT session name (see :class:`occpos.fuse.mqtt.Subscriber`): with QoS >= 1 the broker
    keeps what was published while the aggregator was away."""
    from occpos.fuse.mqtt import Subscriber
    from occpos.progress import Progress
    from occpos.track.output import row_record

    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    sub = Subscriber(url, topic, cfg.mqtt, username=username, password=password, tls_ca=tls_ca, session=session)
    if not sub.wait_connected(connect_timeout):
        refused = sub.connection.refused
        sub.close()
        why = f"refused: {refused}" if refused else f"no connection within {connect_timeout:g} s"
        raise SourceError(f"broker {sub.url.host}:{sub.url.port}: {why}")
    log.info("aggregator subscribed to %s on %s:%d", sub.topic, sub.url.host, sub.url.port)
    engine = FusionEngine(cfg, cameras, body, fps=fps, expected=expected, live=True)
    out = FusedOutput(outdir)
    counters = Counters()
    core_s = 0.0    # sync + cluster + fuse + track (s of wall clock)
    decode_s = 0.0  # JSON decoding and validation
    cpu = {"decode": 0.0, "core": 0.0, "output": 0.0}  # CPU s of this thread per stage (thread_time)
    thread_cpu0, process_cpu0 = time.thread_time(), time.process_time()
    t_start = time.time()
    t_end = t_start + duration if duration else float("inf")
    max_bytes = int(cfg.mqtt.max_message_bytes)
    interrupted = False

    def emit(frames: list[FusedFrame]) -> None:
        out.write_many(frames)
        for ff in frames:
            if publish:
                sub.publish(publish, encode_tracks(ff.macro.index, ff.macro.time,
                                                   [row_record(r, EXTRA_COLUMNS) for r in ff.rows]))

    try:
        with Progress("aggregating", unit="windows", enabled=progress) as bar:
            while time.time() < t_end and not (stop is not None and stop.is_set()):
                batch = sub.get_batch(timeout=0.02)
                now = time.time()
                d0, dc0 = time.perf_counter(), time.thread_time()
                msgs = []
                for item in batch:
                    counters.received += 1
                    counters.bytes += len(item.payload)
                    try:
                        msg = decode_estimates(item.payload, max_bytes, received=item.received,
                                               keypoints=bool(cfg.fuse.joint))
                    except MessageError as exc:
                        counters.error(exc.kind, str(exc), item.topic)
                        continue
                    if np.isfinite(msg.sent):
                        counters.delays.setdefault(msg.camera, []).append(item.received - msg.sent)
                    msgs.append(msg)
                c0, cc0 = time.perf_counter(), time.thread_time()
                decode_s += c0 - d0
                cpu["decode"] += cc0 - dc0
                for msg in msgs:  # a batch is what arrived since the last poll: pushed, then one poll
                    engine.push(msg, now)
                frames = engine.poll(now)
                core_s += time.perf_counter() - c0
                oc0 = time.thread_time()
                cpu["core"] += oc0 - cc0
                emit(frames)
                cpu["output"] += time.thread_time() - oc0
                if frames:
                    bar.advance(len(frames), received=counters.received)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        try:
            emit(engine.flush())
        finally:
            out.close()
            sub.close()
            wall = time.time() - t_start
            summary = engine.summary()
            summary.update({
                "received": counters.received, "bytes": counters.bytes, "dropped": counters.errors,
                "queue_overflow": sub.overflow, "rows": out.rows, "wall_s": wall,
                "core_s": core_s, "decode_s": decode_s,
                # CPU s: this thread per stage, the thread in all, and the process (paho's network thread and
                # queue hand-off are most of the difference)
                "cpu_s": {**cpu, "main_thread": time.thread_time() - thread_cpu0,
                          "process": time.process_time() - process_cpu0},
                "reconnects": max(0, sub.connection.connects - 1), "interrupted": interrupted,
                "network_delay_s": {c: {"mean": float(np.mean(d)), "max": float(np.max(d))}
                                    for c, d in sorted(counters.delays.items()) if d},
            })
            write_json_atomic(outdir / "summary.json", summary)
    if interrupted:
        raise KeyboardInterrupt
    return summary
