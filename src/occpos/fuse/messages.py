"""The MQTT message formats between edge nodes and the aggregator (JSON, versioned).

Per-camera estimates (one message per camera frame, topic e.g. ``occpos/<camera>/people``)::

    {"format": "occpos-estimates/1", "camera": "c1", "frame": 42, "time": 1765569600.125, "sent": 1765569600.131,
     "people": [{"xy": [x, y], "cov": [cxx, cxy, cyy], "z": 0.0, "height": 1.75, "height_known": false,
                 "score": 0.91, "n_used": 11, "method": "wmean",
                 "height_measurement": 1.79,            # optional: this frame's height measurement (m)
                 "keypoints": [[u, v, c], ... 17 rows]}]}  # optional (publisher option)

- ``format``: name and major version; a receiver rejects (counts, logs) any other major version. Minor additions
  are new optional fields, which receivers ignore.
- ``time``: capture time in seconds on the node's clock (Unix epoch for live sources, container time for files)
  plus the node's configured clock offset; the aggregator aligns cameras on it (clocks assumed NTP-synchronised).
  A time that is not a finite number within +-1e10 s (:data:`~occpos.pose.keypoints.MAX_TIME_S`) is refused here
  (kind 'bad_time'); the aggregator also refuses times far from its receive clock (``fuse.max_clock_skew``,
  ``fuse.max_message_age``).
- ``sent``: wall clock at publication (s, informational: lets the aggregator report network delay).
- ``captured`` (optional): wall clock (s, Unix epoch) the node captured the frame (a live source's receive time,
  a file's read time), so that the aggregator can report end-to-end latency (capture -> fused row written). A
  finite number within +-1e10 s when present ('malformed' otherwise); messages without it are accepted.
- ``xy`` metres in the world frame, ``cov`` the (2, 2) covariance as its three distinct entries (m^2), ``z`` feet
  height (m), ``keypoints`` original-image pixels (COCO-17, confidence 0 = not detected).

Fused tracks published by ``occpos aggregate --publish TOPIC``: ``{"format": "occpos-tracks/1", "frame", "time",
"tracks": [positions.csv row as an object, with "cameras"]}``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from operator import attrgetter
from typing import Any

import numpy as np

from occpos.estimate.records import PersonEstimate
from occpos.pose.keypoints import MAX_TIME_S

try:  # a dependency (pyproject): 2.3x (no keypoints) to 4x (with keypoints) faster parsing of these messages
    # than json.loads, measured here; same accept/reject decisions. json stays the fallback.
    from orjson import JSONDecodeError as _FastJSONError
    from orjson import loads as _loads
except ImportError:  # pragma: no cover - depends on the environment
    _loads = json.loads
    _FastJSONError = json.JSONDecodeError

ESTIMATES_FORMAT = "occpos-estimates/1"
TRACKS_FORMAT = "occpos-tracks/1"
_FAMILY = "occpos-estimates/"


class MessageError(ValueError):
    """A received message that cannot be used; ``kind`` is 'malformed', 'oversized', 'version' or 'bad_time'
    (the aggregator adds 'identity' for a camera its topic or the allow-list does not admit)."""

    def __init__(self, kind: str, message: str) -> None:
        super().__init__(message)
        self.kind = kind


_NUM_FIELDS = ("z", "score", "n_used", "height", "height_known", "time")


@dataclass
class EstimateArrays:
    """The numbers fusion uses of N estimates, as columns (one array per quantity instead of N objects).

    Attributes:
        xy: (N, 2) floor positions m; cov: (N, 2, 2) covariances m^2;
        num: (N, 6) [z m, score, n_used, height m (NaN = unknown), height_known 0/1, time s];
        hm: (N,) this frame's height measurement m (NaN = none); cams: (N,) int camera codes.
    """

    xy: np.ndarray
    cov: np.ndarray
    num: np.ndarray
    hm: np.ndarray
    cams: np.ndarray

    def __len__(self) -> int:
        return len(self.xy)

    @classmethod
    def from_estimates(cls, estimates: list[PersonEstimate]) -> EstimateArrays:
        """Columns of ``estimates`` (camera codes in order of first appearance)."""
        n = len(estimates)
        codes: dict[str, int] = {}
        get = attrgetter(*_NUM_FIELDS)
        return cls(np.array([e.xy for e in estimates], np.float64).reshape(n, 2),
                   np.array([e.cov for e in estimates], np.float64).reshape(n, 2, 2),
                   np.array([tuple(map(float, get(e))) for e in estimates], np.float64).reshape(n, 6),
                   np.array([e.height_measurement for e in estimates], np.float64).reshape(n),
                   np.array([codes.setdefault(e.camera, len(codes)) for e in estimates], int).reshape(n))

    @classmethod
    def concat(cls, parts: list[EstimateArrays]) -> EstimateArrays:
        """One window's columns from one part per camera (part k gets camera code k)."""
        sizes = [len(p) for p in parts]
        return cls(np.concatenate([p.xy for p in parts]), np.concatenate([p.cov for p in parts]),
                   np.concatenate([p.num for p in parts]), np.concatenate([p.hm for p in parts]),
                   np.repeat(np.arange(len(parts)), sizes))

    def take(self, idx: np.ndarray) -> EstimateArrays:
        """The rows ``idx`` (int indices)."""
        return EstimateArrays(self.xy[idx], self.cov[idx], self.num[idx], self.hm[idx], self.cams[idx])


@dataclass
class CameraMessage:
    """One camera frame's estimates (what a node publishes and the synchroniser queues).

    Attributes:
        camera: camera id; frame: frame index; time: capture time (s, node clock + offset).
        estimates: the per-person estimates (``camera``, ``frame``, ``time`` filled in).
        sent: publication wall clock (s) or NaN; received: arrival wall clock at the aggregator (s) or NaN;
        captured: the node's capture wall clock (s) or NaN (optional message field).
        arrays: the estimates' numbers as columns, set by :func:`decode_estimates` (their ``xy`` / ``cov`` are
            views into it); None when built otherwise. Whoever edits ``estimates`` afterwards sets it to None.
    """

    camera: str
    frame: int
    time: float
    estimates: list[PersonEstimate] = field(default_factory=list)
    sent: float = float("nan")
    received: float = float("nan")
    arrays: EstimateArrays | None = field(default=None, repr=False, compare=False)
    captured: float = float("nan")


def _r(v: float, nd: int) -> float:
    return round(float(v), nd)


def estimate_to_json(e: PersonEstimate, include_keypoints: bool = True) -> dict:
    cov = np.asarray(e.cov, float)
    d: dict[str, Any] = {
        # 0.1 mm / 1e-10 m^2 resolution: far below any estimate's uncertainty, keeps messages short
        "xy": [_r(e.xy[0], 5), _r(e.xy[1], 5)],
        "cov": [float(f"{cov[0, 0]:.6g}"), float(f"{cov[0, 1]:.6g}"), float(f"{cov[1, 1]:.6g}")],
        "z": _r(e.z, 4), "height": _r(e.height, 4) if math.isfinite(e.height) else None,
        "height_known": bool(e.height_known), "score": _r(e.score, 4), "n_used": int(e.n_used),
        "method": str(e.method),
    }
    hm = e.height_measurement
    if hm is not None and math.isfinite(hm):
        d["height_measurement"] = _r(hm, 4)
    if include_keypoints and e.keypoints is not None:
        kp = np.asarray(e.keypoints, float).reshape(-1, 3)
        d["keypoints"] = [[_r(u, 2), _r(v, 2), _r(c, 4)] for u, v, c in kp]
    return d


def encode_estimates(camera: str, frame: int, time: float, estimates: list[PersonEstimate], *,
                     include_keypoints: bool = True, sent: float | None = None,
                     captured: float | None = None) -> bytes:
    """The JSON payload (UTF-8 bytes) of one camera frame (``sent``, ``captured``: wall clock s, optional)."""
    d: dict[str, Any] = {"format": ESTIMATES_FORMAT, "camera": str(camera), "frame": int(frame),
                         "time": _r(time, 6)}
    if sent is not None:
        d["sent"] = _r(sent, 6)
    if captured is not None and math.isfinite(captured):
        d["captured"] = _r(captured, 6)
    d["people"] = [estimate_to_json(e, include_keypoints) for e in estimates]
    return json.dumps(d, separators=(",", ":"), allow_nan=False).encode()


def _num(v: Any, what: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise MessageError("malformed", f"{what}: expected a finite number, got {v!r:.40}")
    return float(v)


_NUM = (int, float)
_isfinite = math.isfinite


def _time(v: Any) -> float:
    """A message's capture time: a number ('malformed' otherwise), finite and within +-MAX_TIME_S s ('bad_time':
    1e308 overflowed the Kalman prediction, 1e12 moved the time windows past all later traffic)."""
    if isinstance(v, bool) or not isinstance(v, _NUM):
        raise MessageError("malformed", f"time: expected a number (s), got {v!r:.40}")
    if not (_isfinite(v) and -MAX_TIME_S <= v <= MAX_TIME_S):
        raise MessageError("bad_time", f"time: expected a finite capture time within +-{MAX_TIME_S:g} s, got {v!r}")
    return float(v)


def _person_fast(p: Any) -> tuple | None:
    """The numbers of a well-formed person record without keypoints to parse (a few type checks, no per-field
    helper calls): ``(x, y, cxx, cxy, cyy, z, score, n_used, height, height_known, height_measurement, method)``
    with NaN for a missing height / measurement; None when anything is unusual: the caller then runs
    :func:`_person`, which names the problem."""
    try:
        x, y = p["xy"]
        cxx, cxy, cyy = p["cov"]
        h = p.get("height")
        z = p.get("z", 0.0)
        score = p.get("score", 1.0)
        n_used = p.get("n_used", 0)
        hm = p.get("height_measurement")
    except (TypeError, ValueError, KeyError, AttributeError):
        return None
    tx, ty, ta, tb, tc, tz, ts = type(x), type(y), type(cxx), type(cxy), type(cyy), type(z), type(score)
    if not (tx in _NUM and ty in _NUM and ta in _NUM and tb in _NUM and tc in _NUM and tz in _NUM
            and ts in _NUM and type(n_used) is int and (h is None or type(h) in _NUM)
            and (hm is None or type(hm) in _NUM)):
        return None
    if not _isfinite(x + y + cxx + cxy + cyy + z + score + (0.0 if h is None else h) + (0.0 if hm is None else hm)):
        return None
    if cxx <= 0 or cyy <= 0 or cxx * cyy - cxy * cxy <= 0:
        return None
    return (x, y, cxx, cxy, cyy, z, score, n_used, _NAN if h is None else h, bool(p.get("height_known", False)),
            _NAN if hm is None else hm, p.get("method", "wmean"))


_NAN = float("nan")


def _columns(rows: list[tuple], camera: str, frame: int, time: float) -> tuple[list[PersonEstimate], EstimateArrays]:
    """Estimates and their columns from :func:`_person_fast` tuples: one array per message, the estimates' ``xy``
    and ``cov`` are views into it (one array allocation per message instead of three per person)."""
    n = len(rows)
    A = np.array([r[:11] for r in rows], np.float64).reshape(n, 11)
    xy = A[:, 0:2]
    cov = A[:, [2, 3, 3, 4]].reshape(n, 2, 2)
    num = np.empty((n, 6))
    num[:, :5] = A[:, [5, 6, 7, 8, 9]]
    num[:, 5] = time
    arrays = EstimateArrays(xy, cov, num, A[:, 10].copy(), np.zeros(n, int))
    zeros = np.zeros((17, 3))  # shared read-only stand-in for keypoints that were not parsed
    zeros.flags.writeable = False
    ests = []
    for k, r in enumerate(rows):
        hm = r[10]
        ests.append(PersonEstimate(
            xy=xy[k], cov=cov[k], keypoints=zeros, z=float(r[5]), score=float(r[6]), n_used=r[7], height=float(r[8]),
            height_known=r[9], method=str(r[11]), camera=camera, frame=frame, time=time,
            height_measurement=float(hm) if hm == hm else None, has_keypoints=False))  # hm == hm: not NaN
    return ests, arrays


def _person(p: Any, where: str, camera: str, frame: int, time: float, keypoints: bool = True) -> PersonEstimate:
    if not isinstance(p, dict):
        raise MessageError("malformed", f"{where}: expected an object")
    xy = p.get("xy")
    cov = p.get("cov")
    if not isinstance(xy, list) or len(xy) != 2:
        raise MessageError("malformed", f"{where}.xy: expected [x, y]")
    if not isinstance(cov, list) or len(cov) != 3:
        raise MessageError("malformed", f"{where}.cov: expected [cxx, cxy, cyy]")
    x, y = (_num(v, f"{where}.xy") for v in xy)
    cxx, cxy, cyy = (_num(v, f"{where}.cov") for v in cov)
    if cxx <= 0 or cyy <= 0 or cxx * cyy - cxy * cxy <= 0:
        raise MessageError("malformed", f"{where}.cov: not positive definite")
    h = p.get("height")
    height = float("nan") if h is None else _num(h, f"{where}.height")
    kp_raw = p.get("keypoints") if keypoints else None
    if kp_raw is None:
        kp = np.zeros((17, 3))
    else:
        try:
            kp = np.asarray(kp_raw, dtype=np.float64)
        except (TypeError, ValueError):
            raise MessageError("malformed", f"{where}.keypoints: expected 17 rows of [u, v, c]") from None
        if kp.shape != (17, 3) or not np.all(np.isfinite(kp)):
            raise MessageError("malformed", f"{where}.keypoints: expected 17 rows of finite [u, v, c]")
    hm = p.get("height_measurement")
    height_measurement = None if hm is None else _num(hm, f"{where}.height_measurement")
    n_used = p.get("n_used", 0)
    if isinstance(n_used, bool) or not isinstance(n_used, int):
        raise MessageError("malformed", f"{where}.n_used: expected an integer")
    return PersonEstimate(
        xy=np.array([x, y]), cov=np.array([[cxx, cxy], [cxy, cyy]]), keypoints=kp,
        z=_num(p.get("z", 0.0), f"{where}.z"), score=_num(p.get("score", 1.0), f"{where}.score"),
        n_used=n_used, height=height, height_known=bool(p.get("height_known", False)),
        method=str(p.get("method", "wmean")), camera=camera, frame=frame, time=time,
        height_measurement=height_measurement, has_keypoints=kp_raw is not None)


def decode_estimates(payload: bytes, max_bytes: int = 1_000_000, received: float = float("nan"),
                     keypoints: bool = True) -> CameraMessage:
    """Parse one payload; raises :class:`MessageError` (kind 'oversized', 'malformed' or 'version').

    ``keypoints=False`` skips parsing the keypoints (zeros, ``has_keypoints`` False): only the joint fusion
    uses them, and they are most of the decoding time."""
    if len(payload) > max_bytes:
        raise MessageError("oversized", f"message of {len(payload)} bytes exceeds {max_bytes} bytes")
    try:
        obj = _loads(payload)
    except (UnicodeDecodeError, json.JSONDecodeError, _FastJSONError, RecursionError) as exc:
        raise MessageError("malformed", f"not valid JSON ({type(exc).__name__})") from None
    if not isinstance(obj, dict):
        raise MessageError("malformed", "expected a JSON object")
    fmt = obj.get("format")
    if fmt != ESTIMATES_FORMAT:
        if isinstance(fmt, str) and fmt.startswith(_FAMILY):
            raise MessageError("version", f"unsupported version {fmt!r} (this aggregator reads "
                                          f"'{ESTIMATES_FORMAT}')")
        raise MessageError("malformed", f"format: expected '{ESTIMATES_FORMAT}', got {fmt!r:.40}")
    camera = obj.get("camera")
    if not isinstance(camera, str) or not camera:
        raise MessageError("malformed", "camera: expected a non-empty string")
    frame = obj.get("frame")
    if isinstance(frame, bool) or not isinstance(frame, int) or frame < 0:
        raise MessageError("malformed", "frame: expected a non-negative integer")
    time = _time(obj.get("time"))
    people = obj.get("people")
    if not isinstance(people, list):
        raise MessageError("malformed", "people: expected a list")
    rows = []
    for p in people:
        r = None if keypoints and isinstance(p, dict) and p.get("keypoints") is not None else _person_fast(p)
        if r is None:
            break
        rows.append(r)
    arrays = None
    if len(rows) == len(people):  # the common case: every record well-formed, no keypoints to parse
        ests, arrays = _columns(rows, camera, frame, time)
    else:
        ests = [_person(p, f"people[{j}]", camera, frame, time, keypoints) for j, p in enumerate(people)]
    sent = obj.get("sent")
    sent_f = _num(sent, "sent") if sent is not None else float("nan")
    captured = obj.get("captured")
    captured_f = _wall(captured, "captured") if captured is not None else float("nan")
    return CameraMessage(camera, frame, time, ests, sent=sent_f, received=received, arrays=arrays,
                         captured=captured_f)


def _wall(v: Any, what: str) -> float:
    """An optional wall-clock field: a finite number within +-MAX_TIME_S s ('malformed' otherwise)."""
    f = _num(v, what)
    if not -MAX_TIME_S <= f <= MAX_TIME_S:
        raise MessageError("malformed", f"{what}: expected a wall clock within +-{MAX_TIME_S:g} s, got {v!r}")
    return f


def encode_tracks(frame: int, time: float, rows: list[dict]) -> bytes:
    """The JSON payload of one fused frame's tracks (rows as positions.csv objects)."""
    d = {"format": TRACKS_FORMAT, "frame": int(frame), "time": _r(time, 6), "tracks": rows}
    return json.dumps(d, separators=(",", ":"), allow_nan=False, default=_json_default).encode()


def _json_default(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")
