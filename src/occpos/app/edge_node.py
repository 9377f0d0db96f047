"""An edge node without a camera: per-camera estimation from a keypoints file, published over MQTT.

The per-camera estimates come from :class:`occpos.track.stage.CameraStage`, the one stage ``occpos track`` uses
too: ``occpos fuse`` runs one per camera offline (:func:`camera_messages`); :func:`run_node` runs the same stage
and publishes each frame with :class:`EstimatePublisher`, so the live aggregator, the offline command and
``occpos track --publish`` see the same per-camera estimates. Optional publish-side delay / jitter / loss emulate
a bad network for tests and benchmarks (a seeded RNG: reproducible).
"""

from __future__ import annotations

import dataclasses
import heapq
import logging
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from occpos.camera.model import Camera
from occpos.config import Config
from occpos.errors import SourceError
from occpos.estimate.body import BodyModel, default_convention
from occpos.fuse.messages import CameraMessage, encode_estimates
from occpos.fuse.mqtt import EstimatePublisher
from occpos.pose.keypoints import FrameKeypoints, iter_keypoints
from occpos.track.stage import CameraStage

log = logging.getLogger("occpos.node")


def camera_stage(camera: Camera, body: BodyModel | None, cfg: Config, keypoints: str | Path | None = None
                 ) -> CameraStage:
    """The per-camera stage of a fusion input or edge node (the config's method; frames checked for size); no
    ``body``: the shipped default for the ``keypoints`` file's convention (``estimate.body_default``)."""
    if body is None:
        body = BodyModel.default(default_convention(keypoints, choice=cfg.estimate.body_default))
    return CameraStage(camera, body, cfg, frames_name=f"keypoints of camera {camera.name}")


def camera_messages(camera: Camera, keypoints: str | Path, body: BodyModel | None, cfg: Config
                    ) -> Iterator[CameraMessage]:
    """The per-frame messages of one camera's keypoints file (streamed): the camera stage's estimates."""
    stage = camera_stage(camera, body, cfg, keypoints)
    for fk in iter_keypoints(keypoints):
        yield CameraMessage(camera.name, fk.frame, fk.time, stage.process(fk).estimates)


def looped(keypoints: str | Path, passes: int = 1) -> Iterator[FrameKeypoints]:
    """The file's frames ``passes`` times (0 = endlessly; streamed, the file is read again per pass). Each pass
    follows the previous one as a live camera would: frame numbers go on after the last one, and times one mean
    frame period (s; 1 s for a one-frame file) after the last one. An empty file yields nothing."""
    frame_shift, time_shift, k = 0, 0.0, 0
    while passes == 0 or k < passes:
        first: FrameKeypoints | None = None
        last = None
        n = 0
        for fk in iter_keypoints(keypoints):
            first = first or fk
            last = fk
            n += 1
            yield dataclasses.replace(fk, frame=fk.frame + frame_shift, time=fk.time + time_shift) if k else fk
        if first is None or last is None:
            return
        period = (last.time - first.time) / (n - 1) if n > 1 else 1.0
        frame_shift += last.frame - first.frame + 1
        time_shift += last.time - first.time + period
        k += 1


@dataclass
class NetworkEmulation:
    """Publish-side impairments: each message is held ``delay + |N(0, jitter)|`` s, or lost with ``loss``."""

    delay: float = 0.0     # s
    jitter: float = 0.0    # s (standard deviation of a half-normal extra delay)
    loss: float = 0.0      # probability in [0, 1]
    duplicate: float = 0.0  # probability of sending a message twice
    seed: int = 0

    def __post_init__(self) -> None:
        self.rng = np.random.default_rng(self.seed)

    def schedule(self, t_send: float) -> list[float]:
        """Wall-clock times at which the message arrives at the broker ([] = lost)."""
        if self.loss > 0 and self.rng.random() < self.loss:
            return []
        n = 2 if (self.duplicate > 0 and self.rng.random() < self.duplicate) else 1
        return [t_send + self.delay + abs(float(self.rng.normal(0.0, self.jitter))) if self.jitter > 0
                else t_send + self.delay for _ in range(n)]


def run_node(camera: Camera, keypoints: str | Path, url: str, cfg: Config, body: BodyModel | None = None, *,
             speed: float = 1.0, network: NetworkEmulation | None = None, username: str | None = None,
             password: str | None = None, tls_ca: str | None = None, tls_cert: str | None = None,
             tls_key: str | None = None, include_keypoints: bool = True, clock_offset: float = 0.0,
             time_base: float | None = None, max_frames: int | None = None, wait_connected: float = 10.0,
             extra_payloads: Iterable[tuple[int, bytes]] = (), start_at: float | None = None, passes: int = 1,
             duration: float | None = None, catch_up: bool = False) -> dict:
    """Publish a keypoints file's per-camera estimates as a live node would, paced by the frame times.

    ``speed`` scales the pacing (2 = twice real time; 0 = as fast as possible). ``time_base`` (s) is added to
    the file's times (e.g. ``time.time()`` at start, so times look like a live clock). ``extra_payloads``:
    (after frame index, raw bytes) injected verbatim (malformed-message tests). ``start_at`` (Unix time, s):
    the first frame is published then (nodes given the same value run in step, like live cameras sharing an NTP
    clock); ``catch_up``: a node ready only after ``start_at`` skips the frames already due, so that it joins the
    others in step (by default it publishes them late: every capture time then lags the wall clock).
    ``passes``: how many times the file is published (0 = endlessly; :func:`looped`: frame numbers and times keep
    increasing); ``duration`` (s): stop publishing that long after the first frame (after ``start_at`` if given).
    ``wait_connected`` (s): no connection to the broker by then is a :class:`SourceError` (exit 4; nothing is
    published). Returns publish counters: ``sent`` (handed to the MQTT client), ``delivered`` (acknowledged by
    the broker; QoS 0: written), ``undelivered`` (sent but not acknowledged within ``mqtt.flush_timeout`` s of
    the end: lost), ``expired`` (queued longer than ``mqtt.max_backlog_age`` s at a reconnection: not sent,
    see :class:`EstimatePublisher`), ``dropped`` (refused: QoS 0 while disconnected, client queue full).
    """
    inject: dict[int, list[bytes]] = {}
    for k, b in extra_payloads:
        inject.setdefault(int(k), []).append(b)
    pub = EstimatePublisher(url, camera.name, cfg.mqtt, username=username, password=password, tls_ca=tls_ca,
                            tls_cert=tls_cert, tls_key=tls_key, include_keypoints=include_keypoints,
                            clock_offset=clock_offset)
    if wait_connected > 0 and not pub.wait_connected(wait_connected):
        refused = pub.connection.refused
        pub.close(timeout=0.0)
        why = f"refused: {refused}" if refused else f"no connection within {wait_connected:g} s"
        raise SourceError(f"broker {pub.url.host}:{pub.url.port}: {why}; nothing published")
    stage = camera_stage(camera, body, cfg, keypoints)
    held: list[tuple[float, int, bytes]] = []  # (due wall time, seq, payload)
    seq = 0
    t0_wall = time.monotonic()
    if start_at is not None:  # in the past when this node started late (catch_up: it skips what was due)
        t0_wall += start_at - time.time() if catch_up else max(0.0, start_at - time.time())
        time.sleep(max(0.0, t0_wall - time.monotonic()))
    t0_data: float | None = None
    frames = 0
    try:
        for fk in looped(keypoints, passes):
            if (max_frames is not None and frames >= max_frames) or (
                    duration is not None and time.monotonic() - t0_wall >= duration):
                break
            if t0_data is None:
                t0_data = fk.time
            if speed > 0:
                due = t0_wall + (fk.time - t0_data) / speed
                if catch_up and not frames and start_at is not None and due < time.monotonic():
                    continue  # started after start_at: a live camera would not have this frame either
                _release(pub, held, until=due, sleep=True)
                wait = due - time.monotonic()
                if wait > 0:
                    time.sleep(wait)
            captured = time.time()  # the frame is "captured" when it is due (read from the file)
            ests = stage.process(fk).estimates
            t = fk.time + (time_base or 0.0)
            payload = encode_estimates(camera.name, fk.frame, t + clock_offset, ests,
                                       include_keypoints=include_keypoints, sent=time.time(), captured=captured)
            now = time.monotonic()
            arrivals = network.schedule(now) if network is not None else [now]
            for a in arrivals:
                heapq.heappush(held, (a, seq, payload))
                seq += 1
            for b in inject.get(fk.frame, []):
                heapq.heappush(held, (now, seq, b))
                seq += 1
            _release(pub, held, until=time.monotonic())
            frames += 1
        _release(pub, held, until=float("inf"), sleep=True)
    finally:
        pub.close()
    return {"camera": camera.name, "frames": frames, "sent": pub.sent, "delivered": pub.delivered,
            "undelivered": pub.undelivered, "expired": pub.expired, "dropped": pub.dropped, "bytes": pub.bytes}


def _release(pub: EstimatePublisher, held: list[tuple[float, int, bytes]], until: float, sleep: bool = False) -> None:
    while held and (held[0][0] <= until):
        due, _, payload = held[0]
        if sleep:
            wait = due - time.monotonic()
            if wait > 0:
                time.sleep(wait)
        elif due > time.monotonic():
            break
        heapq.heappop(held)
        pub.publish_payload(payload)
