"""The job of ``occpos aggregate``: the live multi-camera aggregator over MQTT (seed 000, Algorithm 1).

Subscribe to the edge nodes' per-camera messages, decode and validate them, synchronise them in time windows,
fuse, track and write (:class:`~occpos.app.fuse_job.FusedOutput`: the same files as ``occpos fuse``), optionally
publishing the fused tracks. Network input is not trusted: malformed, oversized and wrong-version messages, times
that are not finite or far from the receive clock ('bad_time': ``fuse.max_clock_skew`` ahead,
``fuse.max_message_age`` behind) and cameras their topic or the allow-list does not admit ('identity':
``mqtt.bind_topic``, ``mqtt.cameras``) are counted per kind in ``summary.json`` ``dropped`` and dropped before
they reach the synchroniser, so they cannot move its time windows or claim another camera's frames.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from occpos.app.fuse_job import EXTRA_COLUMNS, FusedOutput, write_json_atomic
from occpos.app.live import CameraStatus, LatencyRecorder, LiveConsumer, LiveFrame
from occpos.camera.model import Camera
from occpos.config import Config
from occpos.errors import SourceError
from occpos.estimate.body import BodyModel
from occpos.fuse.engine import FusedFrame, FusionEngine
from occpos.fuse.messages import CameraMessage, MessageError, decode_estimates, encode_tracks
from occpos.fuse.mqtt import Subscriber, check_topic, topic_camera
from occpos.progress import Progress
from occpos.track.output import row_record

log = logging.getLogger("occpos.fuse")

_LOG_FIRST_ERRORS = 10   # malformed messages logged one by one, then every 100th (logs stay readable)


class Counters:
    """Messages received (count, bytes), dropped per kind, and network delays per camera (s)."""

    def __init__(self) -> None:
        self.received = 0
        self.bytes = 0
        self.errors: dict[str, int] = {"malformed": 0, "oversized": 0, "version": 0, "bad_time": 0, "identity": 0}
        self.delays: dict[str, list[float]] = {}

    def error(self, kind: str, text: str, topic: str) -> None:
        self.errors[kind] = self.errors.get(kind, 0) + 1
        total = sum(self.errors.values())
        if total <= _LOG_FIRST_ERRORS or total % 100 == 0:
            log.warning("dropped %s message on %s: %s (%d dropped so far)", kind, topic, text, total)


@dataclass
class StageTimes:
    """Wall-clock s of decoding and of the core (sync + cluster + fuse + track); CPU s of this thread per stage
    (thread_time: not inflated by other threads or processes taking the core)."""

    core_s: float = 0.0
    decode_s: float = 0.0
    cpu: dict[str, float] = field(default_factory=lambda: {"decode": 0.0, "core": 0.0, "output": 0.0})


class InputCheck:
    """What a decoded message must also satisfy (the aggregator's trust rules; module docstring).

    ``topic_filter`` is the subscription: with ``mqtt.bind_topic``, the payload's camera must be the topic level
    its first '+' matched (``occpos/+/people``), or one of the topic's levels when it has no '+'."""

    def __init__(self, topic_filter: str, cfg: Config) -> None:
        self.filter = topic_filter
        self.bind = bool(cfg.mqtt.bind_topic)
        self.allowed = frozenset(cfg.mqtt.cameras)
        self.ahead = float(cfg.fuse.max_clock_skew)
        self.behind = float(cfg.fuse.max_message_age)

    def problem(self, msg: CameraMessage, topic: str, received: float) -> tuple[str, str] | None:
        """(kind, why) when ``msg`` (arrived on ``topic`` at wall clock ``received`` s) is to be dropped."""
        if self.bind:
            cam = topic_camera(self.filter, topic)
            if (msg.camera != cam) if cam is not None else (msg.camera not in topic.split("/")):
                return "identity", (f"camera {msg.camera!r:.40} does not match its topic (expected "
                                    f"{cam!r:.40} from {self.filter}; mqtt.bind_topic)" if cam is not None else
                                    f"camera {msg.camera!r:.40} is not a level of its topic (mqtt.bind_topic)")
        if self.allowed and msg.camera not in self.allowed:
            return "identity", f"camera {msg.camera!r:.40} is not in mqtt.cameras"
        off = msg.time - received
        if self.ahead > 0 and off > self.ahead:
            return "bad_time", (f"capture time {msg.time!r} is {off:.3g} s ahead of the receive clock (more than "
                                "fuse.max_clock_skew: node clocks must be NTP-synchronised Unix time; 0 = no check)")
        if self.behind > 0 and -off > self.behind:
            return "bad_time", (f"capture time {msg.time!r} is {-off:.3g} s behind the receive clock (more than "
                                "fuse.max_message_age; a replay stamped with file time needs fuse.max_clock_skew "
                                "and fuse.max_message_age 0)")
        return None


def _connect(url: str, topic: str | None, cfg: Config, connect_timeout: float, **auth: Any) -> Subscriber:
    """A subscriber connected within ``connect_timeout`` s, else a SourceError saying why."""
    sub = Subscriber(url, topic, cfg.mqtt, **auth)
    if not sub.wait_connected(connect_timeout):
        refused = sub.connection.refused
        sub.close()
        why = f"refused: {refused}" if refused else f"no connection within {connect_timeout:g} s"
        raise SourceError(f"broker {sub.url.host}:{sub.url.port}: {why}")
    log.info("aggregator subscribed to %s on %s:%d", sub.topic, sub.url.host, sub.url.port)
    return sub


def _decode(batch: list[Any], counters: Counters, max_bytes: int, keypoints: bool, check: InputCheck
            ) -> list[CameraMessage]:
    """The valid messages of one batch (the rest counted and dropped)."""
    msgs = []
    for item in batch:
        counters.received += 1
        counters.bytes += len(item.payload)
        try:
            msg = decode_estimates(item.payload, max_bytes, received=item.received, keypoints=keypoints)
        except MessageError as exc:
            counters.error(exc.kind, str(exc), item.topic)
            continue
        bad = check.problem(msg, item.topic, item.received)
        if bad is not None:
            counters.error(bad[0], bad[1], item.topic)
            continue
        if np.isfinite(msg.sent):
            counters.delays.setdefault(msg.camera, []).append(item.received - msg.sent)
        msgs.append(msg)
    return msgs


def window_capture_time(ff: FusedFrame) -> float | None:
    """The earliest member's ``captured`` wall clock (s); without any, the earliest ``sent`` (an upper bound: the
    node captured it earlier by its processing time); None when the messages carry neither."""
    for attr in ("captured", "sent"):
        times = [getattr(m, attr) for m in ff.macro.messages if np.isfinite(getattr(m, attr))]
        if times:
            return min(times)
    return None


def fused_live_frame(ff: FusedFrame, engine: FusionEngine) -> LiveFrame:
    """The live view of one closed window: its rows, its capture time (:func:`window_capture_time`) and every
    camera's health."""
    cams = [CameraStatus(name=c, state="stale" if st.stale else ("ok" if st.messages else "lost"),
                         last_time=st.last_arrival) for c, st in sorted(engine.states.items())]
    return LiveFrame(frame=ff.macro.index, time=ff.macro.time, capture_time=window_capture_time(ff),
                     rows=list(ff.rows), cameras=cams)


class _Aggregation:
    """One aggregator run: subscriber, engine, output and counters; :meth:`poll_once` per batch."""

    def __init__(self, sub: Subscriber, engine: FusionEngine, out: FusedOutput, cfg: Config,
                 publish: str | None, live: list[LiveConsumer] | None = None) -> None:
        self.sub, self.engine, self.out, self.cfg, self.publish = sub, engine, out, cfg, publish
        self.live = list(live or [])  # zones, web console, PLC outputs (occpos.app.live)
        self.counters = Counters()
        self.times = StageTimes()
        self.max_bytes = int(cfg.mqtt.max_message_bytes)
        self.check = InputCheck(sub.topic, cfg)
        self.latency = LatencyRecorder()  # capture (messages' 'captured') -> fused rows written, s

    def emit(self, frames: list[FusedFrame]) -> None:
        self.out.write_many(frames)
        written = time.time()
        for ff in frames:
            captured = [m.captured for m in ff.macro.messages if np.isfinite(m.captured)]
            if captured:  # end to end: the earliest member's capture -> the fused rows written
                self.latency.add(written - min(captured))
            if self.live:
                lf = fused_live_frame(ff, self.engine)
                for c in self.live:
                    c.update(lf)
            if self.publish:
                self.sub.publish(self.publish, encode_tracks(ff.macro.index, ff.macro.time,
                                                             [row_record(r, EXTRA_COLUMNS) for r in ff.rows]))

    def poll_once(self) -> int:
        """Decode what arrived since the last poll, push it, close what windows can be closed; returns how
        many were closed."""
        batch = self.sub.get_batch(timeout=0.02)
        now = time.time()
        t, cpu = self.times, self.times.cpu
        d0, dc0 = time.perf_counter(), time.thread_time()
        msgs = _decode(batch, self.counters, self.max_bytes, bool(self.cfg.fuse.joint), self.check)
        c0, cc0 = time.perf_counter(), time.thread_time()
        t.decode_s += c0 - d0
        cpu["decode"] += cc0 - dc0
        for msg in msgs:  # a batch is what arrived since the last poll: pushed, then one poll
            self.engine.push(msg, now)
        frames = self.engine.poll(now)
        t.core_s += time.perf_counter() - c0
        oc0 = time.thread_time()
        cpu["core"] += oc0 - cc0
        self.emit(frames)
        cpu["output"] += time.thread_time() - oc0
        return len(frames)

    def summary(self, wall: float, interrupted: bool, thread_cpu0: float, process_cpu0: float) -> dict:
        c, t, sub = self.counters, self.times, self.sub
        summary = self.engine.summary()
        summary.update({
            "received": c.received, "bytes": c.bytes, "dropped": c.errors,
            "queue_overflow": sub.overflow, "rows": self.out.rows, "wall_s": wall,
            "core_s": t.core_s, "decode_s": t.decode_s,
            # CPU s: this thread per stage, the thread in all, and the process (paho's network thread and
            # queue hand-off are most of the difference)
            "cpu_s": {**t.cpu, "main_thread": time.thread_time() - thread_cpu0,
                      "process": time.process_time() - process_cpu0},
            "reconnects": max(0, sub.connection.connects - 1), "interrupted": interrupted,
            "latency_ms": self.latency.summary_ms(),
            "network_delay_s": {cam: {"mean": float(np.mean(d)), "max": float(np.max(d))}
                                for cam, d in sorted(c.delays.items()) if d},
        })
        return summary


def run_aggregator(url: str, topic: str | None, outdir: Path, cfg: Config, *, publish: str | None = None,
                   username: str | None = None, password: str | None = None, tls_ca: str | None = None,
                   tls_cert: str | None = None, tls_key: str | None = None, fps: float | None = None,
                   duration: float | None = None, expected: list[str] | None = None,
                   cameras: dict[str, Camera] | None = None, body: BodyModel | None = None,
                   connect_timeout: float = 10.0, progress: bool = True, stop: Any = None,
                   session: str | None = None, live: list[LiveConsumer] | None = None) -> dict:
    """Subscribe, synchronise, fuse, track, write (and publish) until ``duration`` s, ``stop.is_set()`` or Ctrl-C.

    ``session``: persistent MQTT session name (see :class:`occpos.fuse.mqtt.Subscriber`): with QoS >= 1 the broker
    keeps what was published while the aggregator was away. ``tls_cert`` / ``tls_key``: client certificate
    (mutual TLS). ``live``: consumers of every closed window (:mod:`occpos.app.live`: zones, web console, PLC
    outputs), closed at the end. Topics are checked before anything is opened (:class:`InputError`)."""
    if topic:
        check_topic(topic, "--topic", wildcards=True)
    if publish is not None:
        check_topic(publish, "--publish", wildcards=False)
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    sub = _connect(url, topic, cfg, connect_timeout, username=username, password=password, tls_ca=tls_ca,
                   tls_cert=tls_cert, tls_key=tls_key, session=session)
    engine = FusionEngine(cfg, cameras, body, fps=fps, expected=expected, live=True)
    run = _Aggregation(sub, engine, FusedOutput(outdir), cfg, publish, live)
    thread_cpu0, process_cpu0 = time.thread_time(), time.process_time()
    t_start = time.time()
    t_end = t_start + duration if duration else float("inf")
    interrupted = False
    try:
        with Progress("aggregating", unit="windows", enabled=progress) as bar:
            while time.time() < t_end and not (stop is not None and stop.is_set()):
                n = run.poll_once()
                if n:
                    bar.advance(n, received=run.counters.received)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        try:
            run.emit(engine.flush())
        finally:
            run.out.close()
            for c in run.live:
                c.close()
            sub.close()
            summary = run.summary(time.time() - t_start, interrupted, thread_cpu0, process_cpu0)
            write_json_atomic(outdir / "summary.json", summary)
    if interrupted:
        raise KeyboardInterrupt
    return summary
