"""Scene files for ``occpos simulate``: schema, validation and loading.

A scene is YAML (``format: occpos-scene/1`` optional). Every key, its unit and its default; unknown keys are an
error naming the file and the dotted key::

    name: thesis_static          # scene name (default: file stem)
    fps: 10.0                    # frames per second of every camera (Hz)
    duration: 20.0               # s; or `frames: 200` (one of the two)
    seed: 0                      # default random seed (the CLI's --seed overrides it)
    floor_area: [x0, y0, x1, y1] # m, world rectangle used for false positives and plots (default: from paths)
    cameras:                     # one or more
      - file: ../calib/cam.yaml  # camera file (any format Camera.load reads), relative to the scene file
        name: cam0               # optional: rename
      - name: cam1               # or inline: image_size [w, h] px, K 3x3 px, dist (OpenCV), rvec, tvec (m)
        image_size: [1920, 1080]
        K: [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]
        dist: [k1, k2, p1, p2, k3]
        rvec: [rx, ry, rz]       # world -> camera, Rodrigues (rad)
        tvec: [tx, ty, tz]       # world -> camera (m)
        time_offset: 0.0         # s added to this camera's timestamps (clock offset)
    landmarks:                   # optional surveyed floor points (thesis Table 4.1)
      - {id: "21", x: 4.712, y: 1.999}   # m
    people:
      - id: 1                    # integer track id of the truth
        height: 1.80             # m, standing height (top of the head); absent: drawn from the population's
                                 #   stature distribution of `sex`
        sex: male                # male | female: which stature distribution (default: drawn 50/50)
        ratio_spread: 0.025      # relative std of each keypoint's height (default: population.ratio_spread;
                                 #   when absent and proportion_sigma is given: 0, the old behaviour)
        proportion_sigma: 0.0    # absolute std of each keypoint height ratio (fraction of height), added
        ratios: [...]            # 17 keypoint height ratios replacing the anatomical table (e.g. to simulate a
                                 #   person of a given body model); spreads still apply
        bias_sigma: 0.02         # m, this person's slow keypoint bias std (default: population.bias_sigma)
        width_scale: 1.0         # lateral body offsets scale (1 = typical adult scaled by height / 1.75 m)
        start: [x, y]            # m, initial floor position (or the first landmark visited)
        heading: 90              # deg, initial facing direction (0 = +x, 90 = +y)
        speed: 1.2               # m/s default walking speed
        stride: 1.4              # m, gait stride length (two steps: left + right)
        arm_swing: 1.0           # arm swing amplitude relative to the default (0 = none)
        appear: 0.0              # s, time the person enters the scene
        leave: false             # true: the person disappears when the path ends
        path:                    # steps, executed in order
          - {to: [x, y], speed: 1.0, stride: 0.9}   # walk straight to a floor point (speed, stride optional)
          - {pause: 3.0}                       # stand still for s
          - {turn: 360, duration: 8.0}         # turn on the spot by deg over s (positive = counter-clockwise)
          - {visit: "21", pause: 5.0, turn: 0} # walk to a landmark, stand (and turn) there; a visits.csv row
    occluders:
      - {box: {min: [x, y, z], max: [x, y, z]}, name: trolley}   # axis-aligned box, m
      - {plane: {a: [x, y], b: [x, y], z: [z0, z1]}}             # vertical plane between floor points, m
      - {box: {...}, active: [t0, t1]}       # present only between t0 and t1 (s)
      - {box: {...}, during_visit: "21"}     # present only while someone stands on landmark 21 (the thesis
                                             #   moved its trolley in front of each landmark)
    detector: {...}              # the detector model, see occpos.simulate.detector.DetectorModel
                                 #   (detector.convention: yolo | openpose | anatomical keypoint offsets)
    population: {...}            # how people are drawn: ratio spread, slow bias (m, s), statures (m);
                                 #   see occpos.simulate.anthropometry.Population
    zones: {format: occpos-zones/1, ...}   # optional safety zones (inline, or the path of a zone file,
                                 #   relative to the scene file): written as zones.yaml next to truth.csv and
                                 #   checked by occpos.zones.spec (occpos.simulate.zones_section)

The simulated people come from the simulator's own anthropometry (occpos.simulate.anthropometry), never from the
estimator's body model: keypoint heights r_k H (Drillis & Contini / Winter) with a per-person spread, a slowly
varying per-keypoint bias (AR(1), body frame) and the detector convention's systematic offset. Scenes written
before these keys load unchanged and get the defaults (their people are therefore no longer the estimator's).

Landmark visits record the frames during which the person stands on the landmark (after arriving, before
leaving), so evaluation uses standing periods only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from occpos.camera.model import Camera
from occpos.errors import InputError
from occpos.simulate.anthropometry import Population
from occpos.simulate.zones_section import ZonesSection, zones_section

FORMAT_TAG = "occpos-scene/1"

_SCENE_KEYS = {"format", "name", "fps", "duration", "frames", "seed", "floor_area", "cameras", "landmarks",
               "people", "occluders", "detector", "population", "zones"}
_CAMERA_KEYS = {"file", "name", "image_size", "K", "dist", "rvec", "tvec", "time_offset"}
_PERSON_KEYS = {"id", "height", "proportion_sigma", "width_scale", "start", "heading", "speed", "stride",
                "arm_swing", "appear", "leave", "path", "sex", "ratio_spread", "ratios", "bias_sigma"}
_STEP_KEYS = {"to": {"to", "speed", "stride"}, "pause": {"pause", "turn"}, "turn": {"turn", "duration"},
              "visit": {"visit", "pause", "turn", "speed"}}


@dataclass
class Step:
    """One path step: kind in {'to', 'pause', 'turn', 'visit'}; target (2,) m for 'to'/'visit'."""

    kind: str
    target: np.ndarray | None = None
    speed: float | None = None       # m/s
    duration: float = 0.0            # s (pause / turn duration)
    turn: float = 0.0                # rad, total turn during the step
    landmark: str | None = None
    stride: float | None = None      # m, gait stride of this walk ('to' steps; default: the person's)


@dataclass
class PersonSpec:
    id: int
    height: float | None             # m; None: drawn from the population's statures of ``sex``
    start: np.ndarray                # (2,) m
    heading: float                   # rad
    speed: float = 1.2               # m/s; typical walking speed (Bohannon 1997: ~1.3-1.4 m/s self-selected)
    stride: float = 1.4              # m; typical adult stride ~0.8 x height (Winter, gait data)
    proportion_sigma: float = 0.0    # ratio units, absolute (thesis Table 4.3 std of keypoint ratios 0.004-0.014)
    sex: str | None = None           # 'male' | 'female'; None: drawn 50/50
    ratio_spread: float | None = None  # relative; None: the population's (0 when proportion_sigma was given)
    ratios: np.ndarray | None = None   # (17,) replacing the anatomical table
    bias_sigma: float | None = None    # m; None: the population's
    width_scale: float = 1.0
    arm_swing: float = 1.0
    appear: float = 0.0              # s
    leave: bool = False
    steps: list[Step] = field(default_factory=list)


@dataclass
class Occluder:
    """Axis-aligned box (lo, hi (3,) m) or vertical rectangle (a, b (2,) floor points, z0, z1 m)."""

    kind: str                        # 'box' | 'plane'
    lo: np.ndarray | None = None
    hi: np.ndarray | None = None
    a: np.ndarray | None = None
    b: np.ndarray | None = None
    z: tuple[float, float] = (0.0, 0.0)
    name: str = ""
    active: tuple[float, float] | None = None   # s, present only in [t0, t1]; None = always
    during_visit: str | None = None              # landmark id: present while someone stands on it
    windows: list[tuple[float, float]] | None = None  # resolved presence windows (s); None = always


@dataclass
class Scene:
    name: str
    fps: float                       # Hz
    n_frames: int
    cameras: list[Camera]
    time_offsets: dict[str, float]   # s per camera
    people: list[PersonSpec]
    occluders: list[Occluder]
    landmarks: dict[str, np.ndarray]  # id -> (2,) m
    detector: dict
    seed: int = 0
    population: Population = field(default_factory=Population)
    floor_area: tuple[float, float, float, float] | None = None
    source: Path | None = None
    raw: dict = field(default_factory=dict)
    zones: ZonesSection | None = None  # the scene's zones section (unchecked here: occpos.app.simulate_job)


# --------------------------------------------------------------------------- helpers
def _num(v: Any, where: str, lo: float | None = None, hi: float | None = None, strict_lo: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise InputError(f"{where}: expected a finite number, got {v!r}")
    v = float(v)
    if lo is not None and (v < lo or (strict_lo and v == lo)):
        raise InputError(f"{where}: expected a number {'>' if strict_lo else '>='} {lo}, got {v}")
    if hi is not None and v > hi:
        raise InputError(f"{where}: expected a number <= {hi}, got {v}")
    return v


def _vec(v: Any, n: int, where: str) -> np.ndarray:
    if not isinstance(v, (list, tuple)) or len(v) != n:
        raise InputError(f"{where}: expected a list of {n} numbers, got {v!r}")
    return np.array([_num(x, f"{where}[{i}]") for i, x in enumerate(v)])


def _keys(d: Any, allowed: set[str], where: str) -> dict:
    if not isinstance(d, dict):
        raise InputError(f"{where}: expected a mapping, got {type(d).__name__}")
    unknown = set(map(str, d)) - allowed
    if unknown:
        raise InputError(f"{where}: unknown key(s) {', '.join(sorted(unknown))} "
                         f"(expected some of {', '.join(sorted(allowed))})")
    return d


# --------------------------------------------------------------------------- sections
def _camera(d: Any, where: str, base: Path) -> tuple[Camera, float]:
    from occpos.camera.io import camera_from_dict

    d = _keys(d, _CAMERA_KEYS, where)
    offset = _num(d.get("time_offset", 0.0), f"{where}.time_offset")
    if "file" in d:
        extra = set(d) - {"file", "name", "time_offset"}
        if extra:
            raise InputError(f"{where}: 'file' cannot be combined with {', '.join(sorted(extra))}")
        path = Path(str(d["file"]))
        if not path.is_absolute():
            path = base / path
        cam = Camera.load(path)
        if d.get("name"):
            cam.name = str(d["name"])
    else:
        inline = {k: v for k, v in d.items() if k != "time_offset"}
        if "name" not in inline:
            raise InputError(f"{where}: inline camera needs a 'name'")
        cam = camera_from_dict(inline, f"{where}")
    if not cam.has_pose:
        raise InputError(f"{where}: camera {cam.name} has no extrinsics (rvec, tvec)")
    return cam, offset


def _step(d: Any, where: str, landmarks: dict[str, np.ndarray]) -> Step:
    if not isinstance(d, dict):
        raise InputError(f"{where}: expected a mapping such as {{to: [x, y]}}, got {d!r}")
    kinds = [k for k in ("to", "visit", "pause", "turn") if k in d]   # {pause, turn} = a pause with a turn
    if not kinds:
        raise InputError(f"{where}: a step needs one of to, visit, pause, turn")
    kind = kinds[0]
    _keys(d, _STEP_KEYS[kind], where)
    speed = None if d.get("speed") is None else _num(d["speed"], f"{where}.speed", 0.0, strict_lo=True)
    if kind == "to":
        stride = None if d.get("stride") is None else _num(d["stride"], f"{where}.stride", 0.0, strict_lo=True)
        return Step("to", target=_vec(d["to"], 2, f"{where}.to"), speed=speed, stride=stride)
    if kind == "pause":
        return Step("pause", duration=_num(d["pause"], f"{where}.pause", 0.0),
                    turn=math.radians(_num(d.get("turn", 0.0), f"{where}.turn")))
    if kind == "turn":
        dur = _num(d.get("duration", 0.0), f"{where}.duration", 0.0, strict_lo=True)
        return Step("turn", duration=dur, turn=math.radians(_num(d["turn"], f"{where}.turn")))
    lid = str(d["visit"])
    if lid not in landmarks:
        raise InputError(f"{where}.visit: unknown landmark {lid!r} (scene landmarks: "
                         f"{', '.join(landmarks) or 'none'})")
    return Step("visit", target=landmarks[lid].copy(), speed=speed, landmark=lid,
                duration=_num(d.get("pause", 0.0), f"{where}.pause", 0.0),
                turn=math.radians(_num(d.get("turn", 0.0), f"{where}.turn")))


def _person(d: Any, where: str, landmarks: dict[str, np.ndarray]) -> PersonSpec:
    d = _keys(d, _PERSON_KEYS, where)
    if "id" not in d or isinstance(d["id"], bool) or not isinstance(d["id"], int) or d["id"] < 0:
        raise InputError(f"{where}.id: expected a non-negative integer, got {d.get('id')!r}")
    raw_path = d.get("path", []) or []
    if not isinstance(raw_path, list):
        raise InputError(f"{where}.path: expected a list of steps")
    steps = [_step(s, f"{where}.path[{i}]", landmarks) for i, s in enumerate(raw_path)]
    if "start" in d:
        start = _vec(d["start"], 2, f"{where}.start")
    else:
        first = next((s for s in steps if s.target is not None), None)
        if first is None:
            raise InputError(f"{where}: needs 'start' [x, y] (m) or a path with a 'to'/'visit' step")
        start = first.target.copy()
    return PersonSpec(
        id=int(d["id"]),
        height=None if d.get("height") is None else _num(d["height"], f"{where}.height", 0.5, 2.5),
        start=start,
        heading=math.radians(_num(d.get("heading", 0.0), f"{where}.heading")),
        speed=_num(d.get("speed", 1.2), f"{where}.speed", 0.0, strict_lo=True),
        stride=_num(d.get("stride", 1.4), f"{where}.stride", 0.0, strict_lo=True),
        proportion_sigma=_num(d.get("proportion_sigma", 0.0), f"{where}.proportion_sigma", 0.0, 0.1),
        **_person_body(d, where),
        width_scale=_num(d.get("width_scale", 1.0), f"{where}.width_scale", 0.0, 3.0),
        arm_swing=_num(d.get("arm_swing", 1.0), f"{where}.arm_swing", 0.0, 3.0),
        appear=_num(d.get("appear", 0.0), f"{where}.appear", 0.0),
        leave=bool(d.get("leave", False)),
        steps=steps,
    )


def _person_body(d: dict, where: str) -> dict[str, Any]:
    """The anthropometric person keys (sex, ratio_spread, ratios, bias_sigma) -> PersonSpec keyword arguments;
    an absent ratio_spread is 0 when the scene gives the old absolute ``proportion_sigma`` (its old meaning)."""
    sex = d.get("sex")
    if sex is not None and sex not in ("male", "female"):
        raise InputError(f"{where}.sex: expected 'male' or 'female', got {sex!r}")
    spread = d.get("ratio_spread")
    if spread is None and "proportion_sigma" in d:
        spread = 0.0
    ratios = None
    if d.get("ratios") is not None:
        ratios = _vec(d["ratios"], 17, f"{where}.ratios")
        if np.any(ratios < 0) or np.any(ratios > 1.2):
            raise InputError(f"{where}.ratios: expected 17 height ratios in [0, 1.2], got {ratios.tolist()}")
    return {"sex": sex, "ratios": ratios,
            "ratio_spread": None if spread is None else _num(spread, f"{where}.ratio_spread", 0.0, 0.2),
            "bias_sigma": None if d.get("bias_sigma") is None else _num(d["bias_sigma"], f"{where}.bias_sigma",
                                                                       0.0, 0.5)}


def _occluder(d: Any, where: str, landmarks: dict[str, np.ndarray]) -> Occluder:
    d = _keys(d, {"box", "plane", "name", "active", "during_visit"}, where)
    name = str(d.get("name", ""))
    active = None
    if d.get("active") is not None:
        act = _vec(d["active"], 2, f"{where}.active")
        if act[1] < act[0]:
            raise InputError(f"{where}.active: expected [t0, t1] seconds with t0 <= t1, got {act.tolist()}")
        active = (float(act[0]), float(act[1]))
    visit = None if d.get("during_visit") is None else str(d["during_visit"])
    if visit is not None and visit not in landmarks:
        raise InputError(f"{where}.during_visit: unknown landmark {visit!r}")
    if visit is not None and active is not None:
        raise InputError(f"{where}: give 'active' or 'during_visit', not both")
    if ("box" in d) == ("plane" in d):
        raise InputError(f"{where}: expected exactly one of 'box' or 'plane'")
    if "box" in d:
        b = _keys(d["box"], {"min", "max"}, f"{where}.box")
        for k in ("min", "max"):
            if k not in b:
                raise InputError(f"{where}.box: missing '{k}' [x, y, z] (m)")
        lo, hi = _vec(b["min"], 3, f"{where}.box.min"), _vec(b["max"], 3, f"{where}.box.max")
        if np.any(hi <= lo):
            raise InputError(f"{where}.box: max must exceed min on every axis, got min {lo.tolist()} "
                             f"max {hi.tolist()}")
        return Occluder("box", lo=lo, hi=hi, name=name, active=active, during_visit=visit)
    pl = _keys(d["plane"], {"a", "b", "z"}, f"{where}.plane")
    for k in ("a", "b", "z"):
        if k not in pl:
            raise InputError(f"{where}.plane: missing '{k}'")
    a, b = _vec(pl["a"], 2, f"{where}.plane.a"), _vec(pl["b"], 2, f"{where}.plane.b")
    z = _vec(pl["z"], 2, f"{where}.plane.z")
    if np.linalg.norm(b - a) <= 0 or z[1] <= z[0]:
        raise InputError(f"{where}.plane: needs a != b and z0 < z1")
    return Occluder("plane", a=a, b=b, z=(float(z[0]), float(z[1])), name=name, active=active,
                    during_visit=visit)


def parse_scene(data: Any, source: str | Path = "<scene>", base: Path | None = None) -> Scene:
    """Validate a scene mapping (see the module docstring). ``base``: folder for relative camera files."""
    src = str(source)
    d = _keys(data, _SCENE_KEYS, src)
    if d.get("format", FORMAT_TAG) != FORMAT_TAG:
        raise InputError(f"{src}: format: expected '{FORMAT_TAG}', got {d.get('format')!r}")
    base = base if base is not None else (Path(source).parent if source != "<scene>" else Path("."))
    fps = _num(d.get("fps", 10.0), f"{src}: fps", 0.0, strict_lo=True)
    if ("duration" in d) == ("frames" in d):
        raise InputError(f"{src}: give exactly one of 'duration' (s) or 'frames'")
    if "frames" in d:
        nf = d["frames"]
        if isinstance(nf, bool) or not isinstance(nf, int) or nf <= 0:
            raise InputError(f"{src}: frames: expected a positive integer, got {nf!r}")
    else:
        nf = int(round(_num(d["duration"], f"{src}: duration", 0.0, strict_lo=True) * fps))
        nf = max(nf, 1)
    cams_raw = d.get("cameras")
    if not isinstance(cams_raw, list) or not cams_raw:
        raise InputError(f"{src}: cameras: expected a non-empty list")
    cameras, offsets = [], {}
    for i, c in enumerate(cams_raw):
        cam, off = _camera(c, f"{src}: cameras[{i}]", base)
        if cam.name in offsets:
            raise InputError(f"{src}: cameras[{i}]: duplicate camera name {cam.name!r}")
        cameras.append(cam)
        offsets[cam.name] = off
    landmarks: dict[str, np.ndarray] = {}
    for i, lm in enumerate(d.get("landmarks", []) or []):
        w = f"{src}: landmarks[{i}]"
        lm = _keys(lm, {"id", "x", "y"}, w)
        if "id" not in lm:
            raise InputError(f"{w}: missing 'id'")
        landmarks[str(lm["id"])] = np.array([_num(lm.get("x"), f"{w}.x"), _num(lm.get("y"), f"{w}.y")])
    people_raw = d.get("people", []) or []
    if not isinstance(people_raw, list):
        raise InputError(f"{src}: people: expected a list")
    people = [_person(p, f"{src}: people[{i}]", landmarks) for i, p in enumerate(people_raw)]
    ids = [p.id for p in people]
    if len(set(ids)) != len(ids):
        raise InputError(f"{src}: people: ids must be unique, got {ids}")
    occ_raw = d.get("occluders", []) or []
    if not isinstance(occ_raw, list):
        raise InputError(f"{src}: occluders: expected a list")
    occluders = [_occluder(o, f"{src}: occluders[{i}]", landmarks) for i, o in enumerate(occ_raw)]
    det = d.get("detector", {}) or {}
    from occpos.simulate.detector import DetectorModel

    DetectorModel.from_dict(det, f"{src}: detector")  # validate now: one error names the key
    population = Population.from_dict(d.get("population"), f"{src}: population")
    seed = d.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise InputError(f"{src}: seed: expected a non-negative integer, got {seed!r}")
    fa = None
    if d.get("floor_area") is not None:
        v = _vec(d["floor_area"], 4, f"{src}: floor_area")
        if v[2] <= v[0] or v[3] <= v[1]:
            raise InputError(f"{src}: floor_area: expected [x0, y0, x1, y1] with x1 > x0, y1 > y0")
        fa = tuple(float(x) for x in v)
    return Scene(name=str(d.get("name") or (Path(src).stem if src != "<scene>" else "scene")), fps=fps,
                 n_frames=nf, cameras=cameras, time_offsets=offsets, people=people, occluders=occluders,
                 landmarks=landmarks, detector=dict(det), seed=int(seed), floor_area=fa, population=population,
                 source=Path(src) if src != "<scene>" else None, raw=dict(d),
                 zones=None if d.get("zones") is None else zones_section(
                     d["zones"], Path(src) if src != "<scene>" else None, base))


def load_scene(path: str | Path) -> Scene:
    """Read and validate a scene YAML file."""
    from occpos.yamlio import read_yaml

    path = Path(path)
    return parse_scene(read_yaml(path, "scene file"), path, path.parent)
