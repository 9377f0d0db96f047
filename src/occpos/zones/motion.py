"""Moving zones: the machine's floor pose (x, y m, heading rad) by time, from a CSV file or an MQTT topic.

A moving zone's polygon is given in the machine's frame (x forward along the heading, y to its left, metres) and
placed at each frame time t by the machine's pose: world = R(heading(t)) * local + (x(t), y(t)).

* ``moving: {file: pose.csv}``: columns ``time,x,y,heading`` (s, m, m, rad; read with :mod:`occpos.csvio`, one
  line naming file / line / column on a bad cell; times strictly increasing). Between two rows the pose is
  interpolated linearly, the heading on the circle (the shorter way round). A frame time outside the file's
  [first, last] time has no pose: the zone is **fault** with reason 'machine pose'.
* ``moving: {topic: mqtt://[user:password@]host[:port]/machines/press/pose}`` (``mqtts://`` for TLS): a paho
  subscriber thread keeps the newest :data:`BUFFER` poses of JSON payloads ``{"time": s, "x": m, "y": m,
  "heading": rad}``. Network input is never trusted: payloads over :data:`MAX_PAYLOAD` bytes, non-objects,
  missing / non-numeric / non-finite / out-of-range fields and times not after the newest are dropped (counted in
  ``rejected``). At a frame time t the pose is interpolated between buffered poses; after the newest one it is
  held for at most ``max_age`` s (then stale: fault); before the oldest buffered pose it is unknown (fault).

occpos is a monitoring and assistance layer, not a safety-rated device (no PL/SIL): a machine pose from occpos
places a monitoring zone, it does not make the machine's own protective function.
"""

from __future__ import annotations

import json
import math
import threading
from bisect import bisect_right
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol
from urllib.parse import unquote, urlsplit

import numpy as np

from occpos.csvio import read_table
from occpos.errors import InputError

POSE_COLUMNS: dict[str, Any] = {"time": "float", "x": "float", "y": "float", "heading": "float"}
MAX_COORD = 1.0e4        # m: |x|, |y| of a machine on a shop floor; larger is a unit mistake or garbage
MAX_HEADING = 1.0e3      # rad: |heading| (any turn count is wrapped; a larger value is garbage)
MAX_TIME = 1.0e10        # s: Unix times until 2286 (the csvio bound)
MAX_PAYLOAD = 1024       # bytes of one MQTT pose message
BUFFER = 64              # poses kept from the topic (6 s at 10 Hz)
REASON = "machine pose"  # every pose fault reason starts with this


@dataclass(frozen=True)
class MovingSpec:
    """The ``moving:`` mapping of a zone: exactly one of ``file`` (its pose track, read and checked when the zone
    file is read) or ``topic`` (a URL, subscribed when a monitor is built)."""

    file: Path | None = None
    topic: str | None = None
    track: PoseTrack | None = None


class PoseSource(Protocol):
    def pose_at(self, t: float) -> tuple[np.ndarray | None, str]:
        """Frame time t s -> ((3,) x m, y m, heading rad, '') or (None, reason starting with 'machine pose')."""
        ...


def wrap(angle: float) -> float:
    """An angle (rad) -> the same direction in [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def interpolate(times: Sequence[float], poses: Sequence[Any], t: float) -> np.ndarray:
    """(N,) s increasing, (N, 3) poses [x m, y m, heading rad], t in [times[0], times[-1]] -> (3,) pose; x, y
    linear, heading on the circle (the shorter way round), returned in [-pi, pi). Scalar arithmetic: one frame
    needs one lookup per moving zone, where NumPy's per-call overhead would dominate."""
    k = min(max(bisect_right(times, t) - 1, 0), len(times) - 1)
    x, y, h = (float(v) for v in poses[k])
    if k < len(times) - 1:
        a = (t - times[k]) / (times[k + 1] - times[k])
        x1, y1, h1 = (float(v) for v in poses[k + 1])
        x, y, h = x + a * (x1 - x), y + a * (y1 - y), h + a * wrap(h1 - h)
    return np.array([x, y, (h + math.pi) % (2.0 * math.pi) - math.pi])


class PoseTrack:
    """A pose file's rows: ``times`` (N,) s strictly increasing, ``poses`` (N, 3) [x m, y m, heading rad]."""

    def __init__(self, path: Path, times: np.ndarray, poses: np.ndarray) -> None:
        self.path, self.times, self.poses = path, times, poses
        self._times, self._poses = times.tolist(), poses.tolist()   # for the per-frame scalar lookup

    def pose_at(self, t: float) -> tuple[np.ndarray | None, str]:
        t0, t1 = float(self.times[0]), float(self.times[-1])
        if not t0 - 1e-9 <= t <= t1 + 1e-9:
            return None, f"{REASON}: frame time {t:.3f} s outside {self.path.name}'s [{t0:.3f}, {t1:.3f}] s"
        return interpolate(self._times, self._poses, min(max(t, t0), t1)), ""


def read_pose_track(path: str | Path) -> PoseTrack:
    """A pose CSV ``time,x,y,heading`` (s, m, m, rad) -> :class:`PoseTrack`; InputError naming file:line: column
    for a bad cell, a coordinate beyond +-MAX_COORD m or a time not after the previous row's."""
    path = Path(path)
    table = read_table(path, POSE_COLUMNS, what="machine pose CSV")
    rows = np.array([[r["time"], r["x"], r["y"], r["heading"]] for r in table.rows], dtype=float)
    for col, name, bound in ((1, "x", MAX_COORD), (2, "y", MAX_COORD), (3, "heading", MAX_HEADING)):
        bad = np.flatnonzero(np.abs(rows[:, col]) > bound)
        if bad.size:
            i = int(bad[0])
            raise InputError(f"{path}:{table.lines[i]}: {name}: expected |{name}| <= {bound:g} "
                             f"({'rad' if col == 3 else 'm'}), got {rows[i, col]:g}")
    back = np.flatnonzero(np.diff(rows[:, 0]) <= 0)
    if back.size:
        i = int(back[0]) + 1
        raise InputError(f"{path}:{table.lines[i]}: time: expected a time after the previous row's "
                         f"{rows[i - 1, 0]:g} s, got {rows[i, 0]:g}")
    return PoseTrack(path, rows[:, 0].copy(), rows[:, 1:].copy())


def parse_pose_message(payload: bytes) -> tuple[float, np.ndarray] | str:
    """An MQTT payload -> (time s, (3,) pose) or why it was refused (never raises on any bytes)."""
    if len(payload) > MAX_PAYLOAD:
        return f"payload of {len(payload)} bytes > {MAX_PAYLOAD}"
    try:
        msg = json.loads(payload)
    except (ValueError, UnicodeDecodeError):
        return "not JSON"
    if not isinstance(msg, dict):
        return "not a JSON object"
    vals = []
    for key, bound in (("time", MAX_TIME), ("x", MAX_COORD), ("y", MAX_COORD), ("heading", MAX_HEADING)):
        v = msg.get(key)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or abs(v) > bound:
            return f"{key}: expected a finite number within +-{bound:g}, got {v!r}"
        vals.append(float(v))
    if vals[0] < 0:
        return f"time: expected >= 0 s, got {vals[0]}"
    return vals[0], np.array(vals[1:])


@dataclass(frozen=True)
class TopicURL:
    """``mqtt[s]://[user:password@]host[:port]/topic`` split up."""

    host: str
    port: int
    topic: str
    tls: bool
    username: str | None
    password: str | None


def parse_topic_url(text: str, where: str) -> TopicURL:
    """A topic URL -> :class:`TopicURL`; InputError naming ``where`` when it is not one (no wildcards)."""
    u = urlsplit(text)
    try:
        port = u.port
    except ValueError:
        port = -1
    topic = unquote(u.path.lstrip("/"))
    if u.scheme not in ("mqtt", "mqtts") or not u.hostname or not topic or port == -1 or any(
            c in topic for c in "+#\0"):
        raise InputError(f"{where}: expected mqtt://host[:port]/a/topic (or mqtts://; no + or # wildcards), "
                         f"got {text!r}")
    tls = u.scheme == "mqtts"
    return TopicURL(u.hostname, port or (8883 if tls else 1883), topic, tls,
                    unquote(u.username) if u.username else None, unquote(u.password) if u.password else None)


class TopicPoses:
    """The newest poses of one MQTT topic (``on_payload`` is called from paho's thread; ``pose_at`` from the
    monitor's), with the hold limit ``max_age`` s after the newest pose."""

    def __init__(self, url: TopicURL, max_age: float) -> None:
        self.url, self.max_age = url, max_age
        self._lock = threading.Lock()
        self._poses: deque[tuple[float, np.ndarray]] = deque(maxlen=BUFFER)
        self.rejected = 0
        self.last_reject = ""
        self.client: Any = None

    def on_payload(self, payload: bytes) -> None:
        got = parse_pose_message(payload)
        with self._lock:
            if isinstance(got, str) or (self._poses and got[0] <= self._poses[-1][0]):
                self.rejected += 1
                self.last_reject = got if isinstance(got, str) else "time not after the newest pose"
                return
            self._poses.append(got)

    def pose_at(self, t: float) -> tuple[np.ndarray | None, str]:
        with self._lock:
            poses = list(self._poses)
        if not poses:
            return None, f"{REASON}: nothing received on {self.url.topic}"
        newest = poses[-1][0]
        if t > newest + self.max_age:
            return None, f"{REASON}: stale, newest pose {t - newest:.3f} s old > max_age = {self.max_age:g} s"
        if t < poses[0][0]:
            return None, f"{REASON}: frame time {t:.3f} s before the oldest buffered pose {poses[0][0]:.3f} s"
        return interpolate([p[0] for p in poses], [p[1] for p in poses], min(t, newest)), ""

    def start(self) -> TopicPoses:
        """Connect and subscribe in paho's background thread (reconnects by itself); returns self."""
        import paho.mqtt.client as mqtt

        c = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2, protocol=mqtt.MQTTv311)
        if self.url.username is not None:
            c.username_pw_set(self.url.username, self.url.password)
        if self.url.tls:
            c.tls_set()
        c.on_connect = lambda cl, _u, _f, _rc, _p=None: cl.subscribe(self.url.topic, qos=0)
        c.on_message = lambda _cl, _u, m: self.on_payload(bytes(m.payload))
        c.connect_async(self.url.host, self.url.port, keepalive=10)
        c.loop_start()
        self.client = c
        return self

    def stop(self) -> None:
        if self.client is not None:
            self.client.disconnect()
            self.client.loop_stop()
            self.client = None


def open_source(spec: MovingSpec, max_age: float) -> PoseSource:
    """The pose source of a zone: its read pose file, or a started :class:`TopicPoses` subscriber."""
    if spec.topic is not None:
        return TopicPoses(parse_topic_url(spec.topic, "moving.topic"), max_age).start()
    assert spec.track is not None
    return spec.track


def place(local: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """(V, 2) m polygon in the machine frame, (3,) pose [x, y, heading rad] -> (V, 2) world m (no vertex loop)."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return local @ np.array([[c, s], [-s, c]]) + pose[:2]
