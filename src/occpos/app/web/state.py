"""The ``occpos-state/1`` JSON of one live frame (``/api/state``, ``/ws``) and the cameras' health behind it.

Units: x, y, height m; cov m^2 ([xx, xy, yy]); vx, vy m/s; time, latency_p50/p99, last_frame_age s; fps
frames/s. Undefined numbers (NaN, no latency measured yet) are ``null``. Numbers are rounded as in
positions.jsonl (0.1 mm, 1e-8 m^2, 1 us), so a state equals the positions rows of its frame.
"""

from __future__ import annotations

import math
import threading
import time as _time
from collections import deque
from dataclasses import dataclass, field
from typing import Any

from occpos.app.live import CameraStatus, LatencyRecorder, LiveFrame
from occpos.track.tracker import TrackOutput

FORMAT = "occpos-state/1"
FPS_WINDOW_S = 5.0   # frames/s is counted over the last 5 s of arrivals (steady to +-1 frame in 5 s)


def _num(v: float | None, nd: int) -> float | None:
    """A finite number rounded to ``nd`` decimals, else None (JSON null)."""
    return round(float(v), nd) if v is not None and math.isfinite(v) else None


def person_json(r: TrackOutput, camera: str | None) -> dict[str, Any]:
    """One tracked person; ``cameras``: the contributing cameras (fused rows' list; the job's camera for a
    measured single-camera row; [] while coasting)."""
    cams = [c for c in r.cameras.split(";") if c] if r.cameras else ([camera] if camera and not r.predicted else [])
    return {"track_id": int(r.track_id), "x": _num(r.x, 4), "y": _num(r.y, 4),
            "cov": [_num(r.cov[0, 0], 8), _num(r.cov[0, 1], 8), _num(r.cov[1, 1], 8)],
            "vx": _num(r.vx, 4), "vy": _num(r.vy, 4), "height": _num(r.height, 4), "predicted": bool(r.predicted),
            "cameras": cams}


def zones_json(zones: Any) -> list[dict[str, Any]]:
    """The zone consumer's states now (name, state, min_margin m): its ``view`` where it keeps one (the states
    the PLC outputs show: 'inactive' outside the active set, and the watchdog's faults between frames), else its
    ``last`` frame's decisions; [] without zones or before the first decision."""
    if zones is None:
        return []
    view = getattr(zones, "view", None)
    if view is not None:
        return [{"name": z.name, "state": z.state, "min_margin": _num(z.min_margin, 4)} for z in view.zones]
    last = getattr(zones, "last", None)
    if last is None:
        return []
    return [{"name": d.zone, "state": d.state, "min_margin": _num(d.min_margin, 4)} for d in last.decisions]


@dataclass
class _CameraHealth:
    """What the console measured of one camera: arrival times (s, wall clock) and capture latencies."""

    arrivals: deque[float] = field(default_factory=lambda: deque(maxlen=2000))
    latency: LatencyRecorder = field(default_factory=lambda: LatencyRecorder(window=1000))
    last_seen: float | None = None
    last_key: float | None = None
    status: CameraStatus | None = None


class Health:
    """Per camera: frames/s, latency p50 / p99 (capture -> this consumer, s), age of the last frame, and the job's
    drop / reconnect counts and state. ``observe`` runs in the job thread, ``cameras_json`` in the server's."""

    def __init__(self, clock: Any = _time.time) -> None:
        self.clock = clock
        self._cams: dict[str, _CameraHealth] = {}
        self._lock = threading.Lock()

    def observe(self, frame: LiveFrame) -> float | None:
        """Record one frame; returns its capture -> now latency (s, None without a capture time). A camera counts
        as delivering in this frame when its ``last_time`` changed (aggregate; a camera never heard from does not)
        or, without one, when it is the frame's camera or the only one (track)."""
        now = self.clock()
        latency = now - frame.capture_time if frame.capture_time is not None else None
        statuses = frame.cameras or ([CameraStatus(frame.camera_name)] if frame.camera_name else [])
        with self._lock:
            for st in statuses:
                h = self._cams.setdefault(st.name, _CameraHealth())
                h.status = st
                if st.last_time is not None:   # aggregate: a new message since the last window
                    fresh = st.last_time != h.last_key
                else:                          # track: its camera delivered this frame
                    fresh = frame.camera_name is not None and (st.name == frame.camera_name or len(statuses) == 1)
                if not fresh:
                    continue
                h.last_key = st.last_time
                h.last_seen = st.last_time if st.last_time is not None else now
                h.arrivals.append(now)
                if latency is not None:
                    h.latency.add(latency)
        return latency

    def cameras_json(self) -> list[dict[str, Any]]:
        """The ``health.cameras`` list of the state, ages as of now."""
        now = self.clock()
        with self._lock:
            items = list(self._cams.items())
            arrivals = {name: [t for t in h.arrivals if t >= now - FPS_WINDOW_S] for name, h in items}
        return [_camera_json(name, h, arrivals[name], now) for name, h in items]


def _camera_json(name: str, h: _CameraHealth, recent: list[float], now: float) -> dict[str, Any]:
    st = h.status or CameraStatus(name)
    fps = (len(recent) - 1) / (recent[-1] - recent[0]) if len(recent) >= 2 and recent[-1] > recent[0] else None
    age = now - h.last_seen if h.last_seen is not None else None
    return {"name": name, "fps": _num(fps, 3), "latency_p50": _num(h.latency.quantile_s(0.5), 6),
            "latency_p99": _num(h.latency.quantile_s(0.99), 6), "last_frame_age": _num(age, 6),
            "dropped": int(st.dropped), "reconnects": int(st.reconnects), "state": st.state}


def state_json(frame: LiveFrame, zones: Any, cameras: list[dict[str, Any]], broker: str) -> dict[str, Any]:
    """The ``occpos-state/1`` object of one frame (keys in the contract's order)."""
    return {"format": FORMAT, "time": _num(frame.time, 6), "frame": int(frame.frame),
            "people": [person_json(r, frame.camera_name) for r in frame.rows],
            "zones": zones_json(zones), "health": {"cameras": cameras, "broker": broker}}
