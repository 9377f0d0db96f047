"""The zone file, ``format: occpos-zones/1``: one set of separation parameters and the zones (hazard polygons).

::

    format: occpos-zones/1
    approach_speed: 1.6        # K, m/s (ISO 13855 walking approach)
    stop_time: 0.5             # machine stopping time, s
    response_time: 0.2         # occpos response time, s
    intrusion: 0.0             # C, m
    confidence: 0.95           # one-sided: Z = Phi^-1(confidence) * sigma_d
    restart_delay: 2.0         # s a zone must stay below protective before it may leave it
    max_age: 0.5               # s without fresh data -> fault
    zones:
      - name: press
        polygon: [[1.0, 2.0], [3.0, 2.0], [3.0, 4.0], [1.0, 4.0]]   # world metres, z ignored
        warning_margin: 1.0    # m beyond the protective distance

Optional keys (absent: the ISO 13855 form above, a fixed polygon):

* top level or per zone (the zone's value wins): ``machine_speed`` v_r (m/s, the machine's speed toward people)
  and ``machine_stop_distance`` S_s (m, the machine's travel while it stops; absent: v_r * stop_time, constant
  speed until standstill, the conservative bound). With them S is the ISO/TS 15066 protective separation distance
  S_p = S_h + S_r + S_s + C + Z_d + Z_r with S_h = K (response_time + stop_time), S_r = v_r response_time,
  C = ``intrusion``, Z_d = Z (per person, from the track covariance, not in S), Z_r = ``machine_uncertainty``
  (m, top level, default 0; the machine's position uncertainty);
* per zone ``moving: {file: pose.csv}`` or ``{topic: mqtt://host/machines/press/pose}``: the polygon is in the
  machine's frame and placed by its pose at each frame time (:mod:`occpos.zones.motion`); a relative file path is
  relative to the zone file.

Every number is range-checked (:data:`RANGES`, with the reason of each bound), unknown keys are refused, and every
error is one line naming the file and the key (``Z.yaml: zones[0].polygon[2]: expected ...``). A polygon has at
least 3 finite vertices ``[x, y]`` or ``[x, y, z]`` (z ignored), a non-zero area and no crossing edges.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path
from statistics import NormalDist
from typing import Any

import numpy as np

from occpos.errors import InputError
from occpos.yamlio import read_yaml
from occpos.zones.geometry import polygon_problem
from occpos.zones.motion import MovingSpec, parse_topic_url, read_pose_track

FORMAT = "occpos-zones/1"

#: key -> (low, high, low open, high open, unit, why the bounds). The bounds catch unit mistakes (mm for m,
#: ms for s) and impossible values; they are not tuning.
RANGES: dict[str, tuple[float, float, bool, bool, str, str]] = {
    # ISO 13855 K: 1.6 m/s walking, 2.0 m/s hand/arm; 20 m/s is above any human sprint (peak ~12.4 m/s) and
    # refuses mm/s (1600)
    "approach_speed": (0.0, 20.0, True, False, "m/s", "ISO 13855 K: 1.6 walking, 2.0 hand/arm"),
    "stop_time": (0.0, 60.0, False, False, "s", "machine stopping time (measured, ISO 13855 annex)"),
    "response_time": (0.0, 10.0, False, False, "s", "occpos response time (certified devices: 0.08-0.1 s)"),
    # ISO 13855 C is at most 1.2 m (850 mm reach plus margins for coarse detection); 10 m refuses mm
    "intrusion": (0.0, 10.0, False, False, "m", "ISO 13855 C"),
    "confidence": (0.5, 1.0, True, True, "", "one-sided probability: Z = Phi^-1(confidence) * sigma_d >= 0"),
    "restart_delay": (0.0, 3600.0, False, False, "s", "time clear must hold before leaving protective"),
    "max_age": (0.0, 60.0, True, False, "s", "data older than this -> fault"),
    "warning_margin": (0.0, 100.0, False, False, "m", "warning band beyond the protective distance"),
    # ISO/TS 15066 robot speeds are a few m/s (collaborative: <= 1.5 m/s typical); 20 m/s refuses mm/s
    "machine_speed": (0.0, 20.0, False, False, "m/s", "ISO/TS 15066 v_r, the machine's speed toward people"),
    "machine_stop_distance": (0.0, 20.0, False, False, "m", "ISO/TS 15066 S_s, the machine's stopping travel"),
    "machine_uncertainty": (0.0, 10.0, False, False, "m", "ISO/TS 15066 Z_r, the machine's position uncertainty"),
}
_TOP_KEYS = ("format", "approach_speed", "stop_time", "response_time", "intrusion", "confidence",
             "restart_delay", "max_age", "zones")
_TOP_OPTIONAL = ("machine_speed", "machine_stop_distance", "machine_uncertainty")
_ZONE_KEYS = ("name", "polygon", "warning_margin")
_ZONE_OPTIONAL = ("moving", "machine_speed", "machine_stop_distance")
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")  # also an MQTT topic level and an OPC UA node name


@dataclass(frozen=True)
class Zone:
    """One hazard area: ``polygon`` (V, 2) m (x, y; world, or the machine's frame when ``moving``),
    ``warning_margin`` m beyond S; ``machine_speed`` (m/s) / ``machine_stop_distance`` (m): this zone's ISO/TS
    15066 values (None: the file's)."""

    name: str
    polygon: np.ndarray
    warning_margin: float
    moving: MovingSpec | None = None
    machine_speed: float | None = None
    machine_stop_distance: float | None = None


@dataclass(frozen=True)
class ZoneFile:
    """A read zone file: the ISO 13855 parameters (SI units) and the zones, in file order."""

    path: Path
    approach_speed: float
    stop_time: float
    response_time: float
    intrusion: float
    confidence: float
    restart_delay: float
    max_age: float
    zones: tuple[Zone, ...]
    machine_speed: float = 0.0
    machine_stop_distance: float | None = None
    machine_uncertainty: float = 0.0

    @property
    def separation(self) -> float:
        """S = K * T + C (m), T = response_time + stop_time (ISO 13855); per zone see :attr:`separations`."""
        return self.approach_speed * (self.response_time + self.stop_time) + self.intrusion

    def machine_terms(self, zone: Zone, response_time: float | None = None) -> tuple[float, float]:
        """The zone's ISO/TS 15066 machine terms (S_r, S_s) m: S_r = v_r * response_time, S_s = the stopping
        distance given, else v_r * stop_time (0, 0 without a machine speed or stopping distance).
        ``response_time`` s: the live one (default: the file's)."""
        rt = self.response_time if response_time is None else response_time
        v = zone.machine_speed if zone.machine_speed is not None else self.machine_speed
        stop = zone.machine_stop_distance if zone.machine_stop_distance is not None else self.machine_stop_distance
        return v * rt, (v * self.stop_time if stop is None else stop)

    def separations_for(self, response_time: float) -> np.ndarray:
        """(Zn,) m per zone with the response time ``response_time`` s (live: max(file's, measured p99)):
        S_p = S_h + S_r + S_s + C + Z_r (ISO/TS 15066; Z_d is Z, per person), S_h = K (T_r + stop_time)."""
        s_h = self.approach_speed * (response_time + self.stop_time) + self.intrusion
        return np.array([s_h + sum(self.machine_terms(z, response_time)) + self.machine_uncertainty
                         for z in self.zones])

    @property
    def separations(self) -> np.ndarray:
        """(Zn,) m per zone with the file's response_time (:meth:`separations_for`), which is the ISO 13855
        S = K * T + C (+ Z_r) for a zone without machine terms."""
        return self.separations_for(self.response_time)

    @property
    def z_factor(self) -> float:
        """Phi^-1(confidence): Z = z_factor * sigma_d (one-sided normal quantile, unitless)."""
        return NormalDist().inv_cdf(self.confidence)


def _number(path: Path, key: str, value: Any, range_key: str | None = None) -> float:
    """``value`` as a float inside :data:`RANGES` [range_key or key]; InputError naming ``path: key``."""
    lo, hi, lo_open, hi_open, unit, why = RANGES[range_key or key]
    want = f"{'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}{' ' + unit if unit else ''}"
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InputError(f"{path}: {key}: expected a number in {want} ({why}), got {value!r}")
    v = float(value)
    below = v <= lo if lo_open else v < lo
    above = v >= hi if hi_open else v > hi
    if not math.isfinite(v) or below or above:
        raise InputError(f"{path}: {key}: expected a number in {want} ({why}), got {value!r}")
    return v


def _mapping(path: Path, where: str, value: Any, keys: tuple[str, ...],
             optional: tuple[str, ...] = ()) -> dict[str, Any]:
    """``value`` must be a mapping with keys among ``keys`` (all of them required) and ``optional``."""
    if not isinstance(value, dict):
        raise InputError(f"{path}: {where}: expected a mapping with {', '.join(keys)}, got {type(value).__name__}")
    unknown = sorted(str(k) for k in value if k not in keys and k not in optional)
    if unknown:
        raise InputError(f"{path}: {where}: unknown key(s) {', '.join(unknown)} (expected {', '.join(keys)}"
                         f"{'; optional ' + ', '.join(optional) if optional else ''})")
    missing = [k for k in keys if k not in value]
    if missing:
        raise InputError(f"{path}: {where}: missing key(s) {', '.join(missing)}")
    return value


def _vertex(path: Path, where: str, v: Any) -> tuple[float, float]:
    ok = isinstance(v, (list, tuple)) and len(v) in (2, 3) and all(
        isinstance(c, (int, float)) and not isinstance(c, bool) and math.isfinite(c) for c in v)
    if not ok:
        raise InputError(f"{path}: {where}: expected a vertex [x, y] (or [x, y, z]) of finite metres, got {v!r}")
    return float(v[0]), float(v[1])


def _polygon(path: Path, where: str, value: Any) -> np.ndarray:
    """A polygon ``[[x, y], ...]`` -> (V, 2) m; >= 3 finite vertices, non-zero area, no crossing edges."""
    if not isinstance(value, list) or len(value) < 3:
        raise InputError(f"{path}: {where}: expected a list of at least 3 vertices [x, y] in metres, got {value!r}")
    poly = np.array([_vertex(path, f"{where}[{i}]", v) for i, v in enumerate(value)], dtype=float)
    problem = polygon_problem(poly)
    if problem:
        raise InputError(f"{path}: {where}: {problem}")
    return poly


def _moving(path: Path, where: str, value: Any) -> MovingSpec:
    """``{file: pose.csv}`` (read and checked now, relative to the zone file) or ``{topic: mqtt://...}``."""
    if not isinstance(value, dict) or len(value) != 1 or next(iter(value)) not in ("file", "topic") or \
            not isinstance(next(iter(value.values())), str):
        raise InputError(f"{path}: {where}: expected {{file: pose.csv}} or {{topic: mqtt://host/a/topic}}, "
                         f"got {value!r}")
    if "topic" in value:
        parse_topic_url(value["topic"], f"{path}: {where}.topic")
        return MovingSpec(topic=value["topic"])
    file = Path(value["file"])
    file = file if file.is_absolute() else path.parent / file
    return MovingSpec(file=file, track=read_pose_track(file))


def _zone(path: Path, i: int, value: Any) -> Zone:
    where = f"zones[{i}]"
    z = _mapping(path, where, value, _ZONE_KEYS, _ZONE_OPTIONAL)
    name = z["name"]
    if not isinstance(name, str) or not _NAME.fullmatch(name):
        raise InputError(f"{path}: {where}.name: expected 1-64 letters, digits, '_', '.', '-' (starting with a "
                         f"letter or digit), got {name!r}")
    machine = {k: _number(path, f"{where}.{k}", z[k], k) for k in ("machine_speed", "machine_stop_distance")
               if k in z}
    return Zone(name=name, polygon=_polygon(path, f"{where}.polygon", z["polygon"]),
                warning_margin=_number(path, f"{where}.warning_margin", z["warning_margin"], "warning_margin"),
                moving=_moving(path, f"{where}.moving", z["moving"]) if "moving" in z else None, **machine)


def parse_zones(data: Any, path: str | Path) -> ZoneFile:
    """The parsed YAML of a zone file -> :class:`ZoneFile` (every rule of the module docstring)."""
    path = Path(path)
    top = _mapping(path, "top level", data, _TOP_KEYS, _TOP_OPTIONAL)
    if top["format"] != FORMAT:
        raise InputError(f"{path}: format: expected '{FORMAT}', got {top['format']!r}")
    raw = top["zones"]
    if not isinstance(raw, list) or not raw:
        raise InputError(f"{path}: zones: expected a non-empty list of zones, got {raw!r}")
    zones = tuple(_zone(path, i, z) for i, z in enumerate(raw))
    names = [z.name for z in zones]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise InputError(f"{path}: zones: name(s) {', '.join(twice)} given twice")
    nums = {k: _number(path, k, top[k]) for k in (*_TOP_KEYS, *_TOP_OPTIONAL) if k in RANGES and k in top}
    return ZoneFile(path=path, zones=zones, **nums)


def read_zones(path: str | Path) -> ZoneFile:
    """Read and check a zone file (:func:`parse_zones`); InputError with one line naming the file and key."""
    return parse_zones(read_yaml(path, what="zone file"), path)
