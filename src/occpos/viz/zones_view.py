"""``occpos zones show``: the zones, their protective and warning distances and the cameras' floor coverage, on a
floor map in metres and projected onto camera frames (OpenCV drawing; shapely for the offset curves).

* The **protective distance** of a zone is the curve at S (its separation, ISO 13855 S = K * T + C or the ISO/TS
  15066 S_p) around the polygon, the **warning distance** the curve at S + warning_margin: the sets d = S and
  d = S + warning_margin, with d the distance to the polygon the decision uses (0 inside). These are drawn for a
  person of zero uncertainty; the decision moves them out by Z = Phi^-1(confidence) sigma_d per person.
* **Coverage**: each camera's floor footprint (the image border back-projected to z = 0), and per zone the share of
  its warning curve that no camera sees (a point is seen when it projects inside the image, in front of the
  camera); unseen points are marked on the map. On a camera frame, the other cameras' footprints are drawn.
* A moving zone is drawn placed by its machine pose at ``time`` (default: the pose file's first time), with the
  machine's path; a topic zone (no pose offline) in the machine's frame at the origin.

occpos is a monitoring and assistance layer, not a safety-rated device: no PL/SIL.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from occpos.viz.floor_map import MapFrame, draw_cameras, draw_footprints, draw_grid, map_frame, view_footprint
from occpos.zones.motion import place
from occpos.zones.spec import ZoneFile

ZONE_BGR = (0, 200, 255)        # the hazard polygon: amber
PROTECTIVE_BGR = (0, 0, 220)    # the protective distance S: red
WARNING_BGR = (0, 140, 255)     # the warning distance S + warning_margin: orange
UNSEEN_BGR = (200, 0, 200)      # warning-curve points no camera sees: magenta
COVERAGE_BGR = (255, 160, 60)   # another camera's floor footprint on a camera frame: blue
EDGE_SAMPLES = 24               # points per polygon edge when projected (lens distortion bends straight lines)
_LEGEND_PX = 54                 # strip under the map for the axis title and the legend


@dataclass(frozen=True)
class ZoneCurves:
    """One zone as drawn: ``polygon`` (V, 2) m world, ``protective`` / ``warning`` (M, 2) m closed curves at S and
    S + warning_margin, ``unseen`` (K, 2) m points of the warning curve no camera sees, ``seen_share``."""

    name: str
    polygon: np.ndarray
    protective: np.ndarray
    warning: np.ndarray
    unseen: np.ndarray
    seen_share: float
    note: str


def offset_curve(poly: np.ndarray, r: float) -> np.ndarray:
    """(V, 2) m polygon -> (M, 2) m outer boundary of the set within r m of it (round corners; r = 0: itself)."""
    from shapely.geometry import Polygon

    if r <= 0:
        return np.asarray(poly, float)
    return np.asarray(Polygon(poly).buffer(r, quad_segs=16).exterior.coords, float)[:-1]


def densify(curve: np.ndarray, n: int = EDGE_SAMPLES) -> np.ndarray:
    """(V, 2) closed polygon -> (V * n, 2) points along its edges (vectorised)."""
    t = np.arange(n)[:, None, None] / n
    return np.swapaxes(curve[None] + t * (np.roll(curve, -1, axis=0) - curve)[None], 0, 1).reshape(-1, 2)


def seen_by_any(cameras: Sequence[Any], xy: np.ndarray) -> np.ndarray:
    """(N, 2) floor points m -> (N,) bool: inside some camera's image and in front of it."""
    seen = np.zeros(len(xy), bool)
    for cam in cameras:
        uv = cam.project(np.c_[xy, np.zeros(len(xy))])
        w, h = cam.image_size
        with np.errstate(invalid="ignore"):
            seen |= (uv[:, 0] >= 0) & (uv[:, 0] <= w - 1) & (uv[:, 1] >= 0) & (uv[:, 1] <= h - 1)
    return seen


def zone_curves(zf: ZoneFile, cameras: Sequence[Any], time: float | None = None) -> list[ZoneCurves]:
    """Every zone of ``zf`` placed (moving zones at ``time`` s) with its curves and coverage."""
    out = []
    for zone, s in zip(zf.zones, zf.separations.tolist(), strict=True):
        poly, note = zone.polygon, ""
        if zone.moving is not None and zone.moving.track is not None:
            t = float(zone.moving.track.times[0]) if time is None else time
            pose, why = zone.moving.track.pose_at(t)
            poly, note = (place(poly, pose), f"placed at t = {t:g} s") if pose is not None else (poly, why)
        elif zone.moving is not None:
            note = "machine frame (pose from MQTT, not known offline)"
        warn = offset_curve(poly, s + zone.warning_margin)
        pts = densify(warn, 8)
        seen = seen_by_any(cameras, pts)
        out.append(ZoneCurves(zone.name, poly, offset_curve(poly, s), warn, pts[~seen],
                              float(seen.mean()) if len(pts) else 0.0, note))
    return out


def _legend(img: np.ndarray, f: MapFrame, curves: Sequence[ZoneCurves], title: str) -> None:
    y = f.H + 16
    cv2.putText(img, "x (m) right, y (m) up; grid 1 m", (6, y), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1,
                cv2.LINE_AA)
    items = [("zone", ZONE_BGR), ("protective S", PROTECTIVE_BGR), ("warning S + margin", WARNING_BGR),
             ("unseen", UNSEEN_BGR), ("camera coverage", (250, 230, 210))]
    x = 6
    for text, colour in items:
        cv2.rectangle(img, (x, y + 10), (x + 14, y + 22), colour, -1)
        cv2.putText(img, text, (x + 18, y + 21), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (0, 0, 0), 1, cv2.LINE_AA)
        x += 26 + 8 * len(text)
    if title:
        cv2.putText(img, title, (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)


def _draw_zone_map(img: np.ndarray, f: MapFrame, c: ZoneCurves, machine_path: np.ndarray | None) -> None:
    if machine_path is not None and len(machine_path) >= 2:
        cv2.polylines(img, [f.px(machine_path)], False, (150, 150, 150), 1, cv2.LINE_AA)
    cv2.polylines(img, [f.px(c.warning)], True, WARNING_BGR, 2, cv2.LINE_AA)
    cv2.polylines(img, [f.px(c.protective)], True, PROTECTIVE_BGR, 2, cv2.LINE_AA)
    layer = img.copy()
    cv2.fillPoly(layer, [f.px(c.polygon)], ZONE_BGR)
    cv2.addWeighted(layer, 0.5, img, 0.5, 0, img)
    cv2.polylines(img, [f.px(c.polygon)], True, ZONE_BGR, 2, cv2.LINE_AA)
    for q in f.px(c.unseen) if len(c.unseen) else []:
        cv2.circle(img, (int(q[0]), int(q[1])), 3, UNSEEN_BGR, -1, cv2.LINE_AA)
    top = f.px(c.polygon[np.argmax(c.polygon[:, 1])])[0]
    cv2.putText(img, c.name, (int(top[0]) + 4, int(top[1]) - 6), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1,
                cv2.LINE_AA)


def render_zone_map(zf: ZoneFile, cameras: Sequence[Any], curves: Sequence[ZoneCurves], title: str = "") -> \
        np.ndarray:
    """The floor map (H, W, 3) BGR: coverage, grid, cameras, then per zone warning, protective, polygon."""
    pts = [c.warning for c in curves] + [np.asarray(cam.center[:2])[None] for cam in cameras if cam.has_pose]
    f = map_frame(pts)
    img = np.full((f.H + _LEGEND_PX, f.W, 3), 255, np.uint8)
    draw_footprints(img, f, cameras)
    draw_grid(img, f)
    draw_cameras(img, f, cameras)
    for zone, c in zip(zf.zones, curves, strict=True):
        track = zone.moving.track if zone.moving is not None else None
        _draw_zone_map(img, f, c, None if track is None else track.poses[:, :2])
    _legend(img, f, curves, title)
    return img


def draw_on_frame(image: np.ndarray, camera: Any, curves: Sequence[ZoneCurves],
                  others: Sequence[Any] = ()) -> np.ndarray:
    """A copy of the camera's frame with each zone's polygon, protective and warning curves projected (z = 0;
    edges sampled so lens distortion bends them as it bends the floor), and the floor footprints of the ``others``
    cameras (their coverage as this camera sees it, blue)."""
    img = image.copy()
    for cam in others:
        _floor_polyline(img, camera, densify(view_footprint(cam, max_range=30.0), 4), COVERAGE_BGR)
    for c in curves:
        for curve, colour in ((c.warning, WARNING_BGR), (c.protective, PROTECTIVE_BGR), (c.polygon, ZONE_BGR)):
            _floor_polyline(img, camera, densify(curve), colour)
    return img


def _floor_polyline(img: np.ndarray, camera: Any, xy: np.ndarray, colour: tuple[int, int, int]) -> None:
    """(N, 2) floor points m (a closed curve) projected and drawn; points behind the camera are left out (the
    curve is then open) and far-off pixels clipped to +-10 image sizes before the int32 cast."""
    uv = camera.project(np.c_[xy, np.zeros(len(xy))])
    good = np.all(np.isfinite(uv), axis=1)
    if good.sum() >= 2:
        lim = 10.0 * max(camera.image_size)
        px = np.round(np.clip(uv[good], -lim, lim)).astype(np.int32)
        cv2.polylines(img, [px], bool(good.all()), colour, 2, cv2.LINE_AA)
