"""An edge node without a camera: per-camera estimation from a keypoints file, published over MQTT.

:class:`CameraPipeline` is the single-camera stage that fusion consumes (keypoints -> per-person floor
estimates with the person's own height): a :class:`PositionEstimator` plus a per-camera :class:`Tracker`
whose per-track height filters re-estimate each matched person at their measured height (the tracker's
``reestimate`` hook). ``occpos fuse`` runs one per camera offline; :func:`run_node` runs the same pipeline and
publishes each frame with :class:`EstimatePublisher`, so the live aggregator and the offline command see the
same per-camera estimates. Optional publish-side delay / jitter / loss emulate a bad network for tests and
benchmarks (a seeded RNG: reproducible).
"""

from __future__ import annotations

import heapq
import logging
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from occpos.camera.model import Camera
from occpos.estimate.records import PersonEstimate
from occpos.fuse.messages import CameraMessage
from occpos.pose.keypoints import FrameKeypoints, iter_keypoints

log = logging.getLogger("occpos.node")


class CameraPipeline:
    """Keypoints of one camera -> per-person :class:`PersonEstimate` (``camera`` set), frame by frame."""

    def __init__(self, camera: Camera, body: Any, cfg: Any) -> None:
        from occpos.estimate.estimator import PositionEstimator
        from occpos.track.tracker import Tracker

        self.camera = camera
        self.cfg = cfg
        self.estimator = PositionEstimator(camera, body, cfg.estimate)
        self.tracker = Tracker(cfg.track, cfg.height)
        self._checked = False

    def process(self, fk: FrameKeypoints) -> list[PersonEstimate]:
        if not self._checked:
            self.camera.check_size((fk.width, fk.height), source=f"keypoints of camera {self.camera.name}")
            self._checked = True
        h0, s0 = self.cfg.height.default, self.cfg.height.default_sigma
        people, ests = [], []
        for p in fk.people:
            e = self.estimator.estimate(p, h0, s0, frame=fk.frame, time=fk.time)
            if e is None:
                continue
            e.extra["height_measurement"] = self.estimator.measure_height(p)
            people.append(p)
            ests.append(e)

        def reestimate(i: int, height: float, sigma: float) -> PersonEstimate | None:
            new = self.estimator.estimate(people[i], height, sigma, frame=fk.frame, time=fk.time)
            if new is not None:
                new.height_known = True
            return new

        self.tracker.step(fk.frame, fk.time, ests, reestimate=reestimate)
        out = list(self.tracker.last_estimates)
        for e in out:
            e.camera = self.camera.name
            e.frame, e.time = fk.frame, fk.time
        return out

    def message(self, fk: FrameKeypoints) -> CameraMessage:
        return CameraMessage(self.camera.name, fk.frame, fk.time, self.process(fk))


def camera_messages(camera: Camera, keypoints: str | Path, body: Any, cfg: Any) -> Iterator[CameraMessage]:
    """The per-frame messages of one camera's keypoints file (streamed)."""
    pipe = CameraPipeline(camera, body, cfg)
    for fk in iter_keypoints(keypoints):
        yield pipe.message(fk)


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


def run_node(camera: Camera, keypoints: str | Path, url: str, cfg: Any, body: Any = None, *,
             speed: float = 1.0, network: NetworkEmulation | None = None, username: str | None = None,
             password: str | None = None, tls_ca: str | None = None, include_keypoints: bool = True,
             clock_offset: float = 0.0, time_base: float | None = None, max_frames: int | None = None,
             wait_connected: float = 10.0, extra_payloads: Iterable[tuple[int, bytes]] = (),
             start_at: float | None = None) -> dict:
    """Publish a keypoints file's per-camera estimates as a live node would, paced by the frame times.

    ``speed`` scales the pacing (2 = twice real time; 0 = as fast as possible). ``time_base`` (s) is added to
    the file's times (e.g. ``time.time()`` at start, so times look like a live clock). ``extra_payloads``:
    (after frame index, raw bytes) injected verbatim (malformed-message tests). ``start_at`` (Unix time, s):
    the first frame is published then (nodes given the same value run in step, like live cameras sharing an NTP
    clock). Returns publish counters.
    """
    from occpos.estimate.body import BodyModel
    from occpos.fuse.mqtt import EstimatePublisher

    body = body if body is not None else BodyModel.default()
    inject: dict[int, list[bytes]] = {}
    for k, b in extra_payloads:
        inject.setdefault(int(k), []).append(b)
    pub = EstimatePublisher(url, camera.name, cfg.mqtt, username=username, password=password, tls_ca=tls_ca,
                            include_keypoints=include_keypoints, clock_offset=clock_offset,
                            wait_connected=wait_connected)
    pipe = CameraPipeline(camera, body, cfg)
    held: list[tuple[float, int, bytes]] = []  # (due wall time, seq, payload)
    seq = 0
    t0_wall = time.monotonic()
    if start_at is not None:
        t0_wall += max(0.0, start_at - time.time())
        time.sleep(max(0.0, t0_wall - time.monotonic()))
    t0_data: float | None = None
    frames = 0
    from occpos.fuse.messages import encode_estimates

    try:
        for fk in iter_keypoints(keypoints):
            if max_frames is not None and frames >= max_frames:
                break
            if t0_data is None:
                t0_data = fk.time
            if speed > 0:
                due = t0_wall + (fk.time - t0_data) / speed
                _release(pub, held, until=due, sleep=True)
                wait = due - time.monotonic()
                if wait > 0:
                    time.sleep(wait)
            ests = pipe.process(fk)
            t = fk.time + (time_base or 0.0)
            payload = encode_estimates(camera.name, fk.frame, t + clock_offset, ests,
                                       include_keypoints=include_keypoints, sent=time.time())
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
    return {"camera": camera.name, "frames": frames, "sent": pub.sent, "dropped": pub.dropped,
            "bytes": pub.bytes}


def _release(pub: Any, held: list[tuple[float, int, bytes]], until: float, sleep: bool = False) -> None:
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
