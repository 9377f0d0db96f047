"""Top-down floor map PNG (OpenCV only): 1 m grid, landmarks, cameras with their view, trajectories per track.

World x points right and world y up in the picture. The camera's view is the floor footprint of the image
border (back-projected onto z = 0, cut at ``max_range`` metres where the border looks above the horizon).

map.png (:func:`render_map`): the map area is cropped to where people walk (every track sample, and the
landmarks, + 1 m); a camera off it is an arrow at the map's edge towards it, labelled with its height and
distance. Tick labels in metres and the axis titles sit in margins around the area. Per track: the last
:data:`TAIL_S` seconds solid in the track's colour (:func:`occpos.viz.overlay.track_colour`: ids less than 12 apart
never share one), the earlier part faint; coasting samples as white dots ringed in the colour; 95 % ellipses at
:data:`N_ELLIPSES` samples (first, middle, last); hollow start, filled end. Labels (track ids, landmarks,
cameras) are placed by :mod:`occpos.viz.labels`: never over one another.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from occpos.atomic import write_bytes_atomic
from occpos.errors import InputError
from occpos.viz.labels import Label, draw_labels, text_size
from occpos.viz.overlay import ellipse_points, track_colour

_TARGET_PX = 1000        # longer side of the map in pixels (readable on a screen, small PNG)
_PPM_RANGE = (15, 200)   # px per metre bounds: 15 keeps a 60 m site on screen, 200 a 5 m cell readable
_MARGIN_M = 1.0          # m around the content
_BORDER_SAMPLES = 16     # points per image side for the view footprint
_LEFT, _TOP, _RIGHT, _BOTTOM = 58, 34, 20, 52   # px margins around the map area: tick labels, axis titles
_LEGEND_H = 48           # px: two legend lines under the map
_FONT = cv2.FONT_HERSHEY_SIMPLEX
_CAMERA = (120, 60, 0)   # BGR of cameras
_FAINT = 0.3             # opacity of a track's older part over the white map
_K95 = float(np.sqrt(-2.0 * np.log(0.05)))  # 2-D Gaussian: the 95 % ellipse is 2.448 sigma (chi-square, 2 dof)
TAIL_S = 10.0            # s: the end of each track drawn solid
N_ELLIPSES = 3           # 95 % ellipses per track (first, middle, last sample)


def load_landmarks(path: str | Path) -> list[tuple[str, float, float]]:
    """LANDMARKS.csv (``id,x,y[,z]`` metres, :func:`occpos.camera.landmarks.read_landmarks`) -> list of (id, x, y)."""
    from occpos.camera.landmarks import read_landmarks

    t = read_landmarks(path)
    return [(lid, float(x), float(y)) for lid, (x, y, _z) in zip(t.ids, t.values, strict=True)]


def view_footprint(camera: Any, max_range: float = 30.0) -> np.ndarray:
    """(M, 2) floor polygon seen by the camera: image border back-projected to z = 0, capped at max_range m."""
    w, h = camera.image_size
    t = np.linspace(0.0, 1.0, _BORDER_SAMPLES, endpoint=False)
    zero, one = np.zeros_like(t), np.ones_like(t)
    border = np.concatenate([np.c_[t, zero], np.c_[one, t], np.c_[1 - t, one], np.c_[zero, 1 - t]]) * [w - 1, h - 1]
    c = camera.center
    d = camera.rays(border)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = -c[2] / d[:, 2]
    horiz = np.linalg.norm(d[:, :2], axis=1)
    cap = max_range / np.maximum(horiz, 1e-9)
    s = np.where(np.isfinite(s) & (s > 0), np.minimum(s, cap), cap)  # above the horizon: cut at max_range
    return c[:2] + s[:, None] * d[:, :2]


@dataclass
class TrackPath:
    """One track's samples in time order: ``xy`` (n, 2) m, ``t`` (n,) s (NaN when unknown), ``cov`` (n, 2, 2) m^2
    (NaN when the rows have none), ``predicted`` (n,) bool (coasting)."""

    track_id: int
    xy: np.ndarray
    t: np.ndarray
    cov: np.ndarray
    predicted: np.ndarray


def _num(v: Any) -> float:
    return float(v) if v not in (None, "") else float("nan")


def _row_values(r: Any) -> tuple[Any, ...]:
    """(track_id, x, y, time, cov_xx, cov_xy, cov_yy, predicted) of a TrackOutput or a positions.csv dict (time
    and covariance NaN where the rows have none)."""
    if isinstance(r, dict):
        pred = r.get("predicted", False)
        pred = pred.strip().lower() == "true" if isinstance(pred, str) else bool(pred)
        return (int(r["track_id"]), float(r["x"]), float(r["y"]), _num(r.get("time")),
                *(_num(r.get(k)) for k in ("cov_xx", "cov_xy", "cov_yy")), pred)
    c = np.asarray(getattr(r, "cov", np.full((2, 2), np.nan)), float)
    return (int(r.track_id), float(r.x), float(r.y), float(getattr(r, "time", np.nan)), c[0, 0], c[0, 1], c[1, 1],
            bool(getattr(r, "predicted", False)))


def track_paths(rows: Iterable[Any]) -> list[TrackPath]:
    """Rows (TrackOutput or positions.csv dicts) -> one :class:`TrackPath` per track id (finite x, y only)."""
    vals = [_row_values(r) for r in rows]
    if not vals:
        return []
    tid = np.array([v[0] for v in vals])
    num = np.array([v[1:7] for v in vals], float)
    pred = np.array([v[7] for v in vals], bool)
    keep = np.isfinite(num[:, 0]) & np.isfinite(num[:, 1])
    out = []
    for i in np.unique(tid[keep]):
        m = keep & (tid == i)
        xx, xy, yy = num[m, 3], num[m, 4], num[m, 5]
        cov = np.stack([np.c_[xx, xy], np.c_[xy, yy]], axis=1)
        out.append(TrackPath(int(i), num[m, :2], num[m, 2], cov, pred[m]))
    return out


@dataclass
class MapFrame:
    """A top-down map's pixel frame: extent (x0, y0, x1, y1) m, ``ppm`` px per metre, map size ``W`` x ``H`` px
    (world x right, world y up)."""

    x0: float
    y0: float
    x1: float
    y1: float
    ppm: float
    W: int
    H: int

    def px(self, xy: Any) -> np.ndarray:
        """(N, 2) m -> (N, 2) int32 pixels (u right, v down)."""
        p = np.atleast_2d(np.asarray(xy, float))
        uv = np.c_[(p[:, 0] - self.x0) * self.ppm, (self.y1 - p[:, 1]) * self.ppm]
        return np.asarray(np.round(uv), dtype=np.int32)


def map_frame(points: Sequence[np.ndarray], extent: tuple[float, float, float, float] | None = None) -> MapFrame:
    """The frame of a map holding ``points`` (each (k, 2) m) + a 1 m margin, on whole metres; or of ``extent``."""
    if extent is None:
        allp = np.concatenate(points) if points else np.array([[0.0, 0.0], [5.0, 5.0]])
        lo, hi = allp.min(axis=0) - _MARGIN_M, allp.max(axis=0) + _MARGIN_M
        hi = np.maximum(hi, lo + 2.0)
        x0, y0, x1, y1 = float(np.floor(lo[0])), float(np.floor(lo[1])), float(np.ceil(hi[0])), float(np.ceil(hi[1]))
    else:
        x0, y0, x1, y1 = extent
    ppm = float(np.clip(_TARGET_PX / max(x1 - x0, y1 - y0), *_PPM_RANGE))
    return MapFrame(x0, y0, x1, y1, ppm, int(np.ceil((x1 - x0) * ppm)) + 1, int(np.ceil((y1 - y0) * ppm)) + 1)


def draw_footprints(img: np.ndarray, f: MapFrame, cameras: Sequence[Any]) -> None:
    """Each posed camera's view footprint, filled light blue, blended into ``img`` (under everything else)."""
    for cam in cameras:
        if not cam.has_pose:
            continue
        fp = f.px(view_footprint(cam, max_range=2 * max(f.x1 - f.x0, f.y1 - f.y0)))
        layer = img.copy()
        cv2.fillPoly(layer, [fp], (250, 230, 210))
        cv2.addWeighted(layer, 0.6, img, 0.4, 0, img)


def tick_step(f: MapFrame, min_px: float = 45.0) -> int:
    """Metres between labelled ticks: the smallest of 1, 2, 5, 10, 20, 50 m that is ``min_px`` px wide."""
    return next((s for s in (1, 2, 5, 10, 20) if s * f.ppm >= min_px), 50)


def draw_grid_lines(img: np.ndarray, f: MapFrame) -> None:
    """1 m grid (every tick step when 1 m is under 8 px), the x = 0 and y = 0 lines darker."""
    step = 1 if f.ppm >= 8 else tick_step(f)
    for gx in range(int(np.ceil(f.x0 / step)) * step, int(np.floor(f.x1)) + 1, step):
        u = int(round((gx - f.x0) * f.ppm))
        cv2.line(img, (u, 0), (u, f.H - 1), (200, 200, 200) if gx else (120, 120, 120), 1)
    for gy in range(int(np.ceil(f.y0 / step)) * step, int(np.floor(f.y1)) + 1, step):
        v = int(round((f.y1 - gy) * f.ppm))
        cv2.line(img, (0, v), (f.W - 1, v), (200, 200, 200) if gy else (120, 120, 120), 1)


def draw_grid(img: np.ndarray, f: MapFrame) -> None:
    """1 m grid (the x = 0 and y = 0 lines darker), labels inside the map every metre (every 5 m when wide)."""
    draw_grid_lines(img, f)
    step = 1 if f.x1 - f.x0 <= 20 and f.y1 - f.y0 <= 20 else 5
    for gx in range(int(np.ceil(f.x0)), int(np.floor(f.x1)) + 1):
        if gx % step == 0:
            u = int(round((gx - f.x0) * f.ppm))
            cv2.putText(img, f"{gx}", (u + 2, f.H - 4), _FONT, 0.35, (90, 90, 90), 1, cv2.LINE_AA)
    for gy in range(int(np.ceil(f.y0)), int(np.floor(f.y1)) + 1):
        if gy % step == 0:
            v = int(round((f.y1 - gy) * f.ppm))
            cv2.putText(img, f"{gy}", (2, v - 2), _FONT, 0.35, (90, 90, 90), 1, cv2.LINE_AA)


def draw_axes(img: np.ndarray, f: MapFrame, left: int, top: int) -> None:
    """Tick labels (font 0.5) and the axis titles 'x (m)', 'y (m)' in the margins around the map placed at
    (``left``, ``top``) px of ``img``."""
    step = tick_step(f)
    cv2.rectangle(img, (left - 1, top - 1), (left + f.W, top + f.H), (60, 60, 60), 1)
    for gx in range(int(np.ceil(f.x0 / step)) * step, int(np.floor(f.x1)) + 1, step):
        u = left + int(round((gx - f.x0) * f.ppm))
        w = text_size(f"{gx}", 0.5)[0]
        cv2.line(img, (u, top + f.H), (u, top + f.H + 5), (60, 60, 60), 1)
        cv2.putText(img, f"{gx}", (u - w // 2, top + f.H + 22), _FONT, 0.5, (30, 30, 30), 1, cv2.LINE_AA)
    for gy in range(int(np.ceil(f.y0 / step)) * step, int(np.floor(f.y1)) + 1, step):
        v = top + int(round((f.y1 - gy) * f.ppm))
        w = text_size(f"{gy}", 0.5)[0]
        cv2.line(img, (left - 5, v), (left, v), (60, 60, 60), 1)
        cv2.putText(img, f"{gy}", (left - 8 - w, v + 6), _FONT, 0.5, (30, 30, 30), 1, cv2.LINE_AA)
    cv2.putText(img, "x (m)", (left + f.W // 2 - 20, top + f.H + 44), _FONT, 0.55, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(img, "y (m)", (max(left - 50, 2), top - 10), _FONT, 0.55, (0, 0, 0), 1, cv2.LINE_AA)


def draw_cameras(img: np.ndarray, f: MapFrame, cameras: Sequence[Any], labels: list[Label] | None = None) -> None:
    """Each posed camera: a dot at its floor point, a 1 m arrow along its view, its name and height (into
    ``labels`` to be placed with the others, else drawn beside the dot)."""
    for cam in cameras:
        if not cam.has_pose:
            continue
        c = f.px(cam.center[:2])[0]
        ax = cam.optical_axis[:2]
        n = np.linalg.norm(ax)
        tip = f.px(cam.center[:2] + (ax / n if n > 1e-9 else ax) * 1.0)[0]
        cv2.arrowedLine(img, tuple(map(int, c)), tuple(map(int, tip)), _CAMERA, 2, cv2.LINE_AA, tipLength=0.3)
        cv2.circle(img, tuple(map(int, c)), 5, _CAMERA, -1, cv2.LINE_AA)
        text = f"{cam.name} ({cam.height:.1f} m)"
        if labels is None:
            cv2.putText(img, text, (int(c[0]) + 6, int(c[1]) - 6), _FONT, 0.45, _CAMERA, 1, cv2.LINE_AA)
        else:
            labels.append(Label(text, (float(c[0]), float(c[1])), _CAMERA))


def inside(f: MapFrame, xy: np.ndarray) -> bool:
    """Whether the (2,) m point lies on the map."""
    return bool(f.x0 <= xy[0] <= f.x1 and f.y0 <= xy[1] <= f.y1)


def draw_camera_insets(img: np.ndarray, f: MapFrame, cameras: Sequence[Any], labels: list[Label]) -> None:
    """Cameras off the cropped map: an arrow at the map's edge, on the line from the map's centre to the camera,
    pointing the way the camera looks; the label says its name, height and how far off the map it stands."""
    mid = np.array([(f.x0 + f.x1) / 2, (f.y0 + f.y1) / 2])
    half = np.array([(f.x1 - f.x0) / 2, (f.y1 - f.y0) / 2]) * 0.94  # a little inside the edge
    for cam in cameras:
        d = cam.center[:2] - mid
        edge = mid + d / max(np.max(np.abs(d) / half), 1e-9)
        off = float(np.linalg.norm(cam.center[:2] - edge))
        ax = cam.optical_axis[:2]
        n = np.linalg.norm(ax)
        ax = ax / n if n > 1e-9 else -d / np.linalg.norm(d)
        c = f.px(edge)[0]
        tip = c + np.array([ax[0], -ax[1]]) * 40.0
        cv2.arrowedLine(img, tuple(map(int, c)), tuple(map(int, tip)), _CAMERA, 2, cv2.LINE_AA, tipLength=0.3)
        cv2.circle(img, tuple(map(int, c)), 5, _CAMERA, -1, cv2.LINE_AA)
        labels.append(Label(f"{cam.name} ({cam.height:.1f} m high, {off:.0f} m off the map)",
                            (float(c[0]), float(c[1])), _CAMERA))


def crop_extent(paths: Sequence[TrackPath], landmarks: Sequence[tuple[str, float, float]],
                cameras: Sequence[Any]) -> list[np.ndarray]:
    """The points the map is cropped to: where people walk (every track sample) and the landmarks; the cameras
    only when there is neither."""
    pts = [p.xy for p in paths] + [np.array([[x, y]]) for _, x, y in landmarks]
    return pts or [np.asarray(c.center[:2])[None] for c in cameras if c.has_pose]


def faint(colour: tuple[int, int, int], alpha: float = _FAINT) -> tuple[int, int, int]:
    """``colour`` blended at ``alpha`` over white (the map's background)."""
    return tuple(int(round(255 - alpha * (255 - c))) for c in colour)  # type: ignore[return-value]


def _polyline(img: np.ndarray, pts: np.ndarray, colour: tuple[int, int, int], thickness: int) -> None:
    if len(pts) >= 2:
        cv2.polylines(img, [pts.astype(np.int32)], False, colour, thickness, cv2.LINE_AA)


def draw_track(img: np.ndarray, f: MapFrame, p: TrackPath, tail_s: float, n_ellipses: int) -> Label:
    """One track: the last ``tail_s`` seconds solid, the rest faint; coasting samples as white dots ringed in the
    track's colour; 95 % ellipses at ``n_ellipses`` times (first to last); hollow start, filled end; its label."""
    colour = track_colour(p.track_id)
    uv = f.px(p.xy)
    t_end = np.nanmax(p.t) if np.isfinite(p.t).any() else np.nan
    first = int(np.argmax(p.t >= t_end - tail_s)) if np.isfinite(t_end) else 0  # rows are in time order
    recent = np.arange(len(uv)) >= first
    _polyline(img, uv[:first + 1], faint(colour), 1)
    _polyline(img, uv[first:], colour, 2)
    for q, is_recent in zip(uv[p.predicted], recent[p.predicted], strict=True):
        cv2.circle(img, tuple(map(int, q)), 4, colour if is_recent else faint(colour), 2, cv2.LINE_AA)
        cv2.circle(img, tuple(map(int, q)), 2, (255, 255, 255), -1, cv2.LINE_AA)
    for i in np.unique(np.linspace(0, len(uv) - 1, n_ellipses).round().astype(int)) if n_ellipses else []:
        if np.isfinite(p.cov[i]).all():
            ring = f.px(ellipse_points(p.xy[i], p.cov[i], n_sigma=_K95))
            cv2.polylines(img, [ring], True, colour if recent[i] else faint(colour, 0.6), 1, cv2.LINE_AA)
    cv2.circle(img, tuple(map(int, uv[0])), 4, colour if recent[0] else faint(colour), 1, cv2.LINE_AA)
    cv2.circle(img, tuple(map(int, uv[-1])), 5, colour, -1, cv2.LINE_AA)
    cv2.circle(img, tuple(map(int, uv[-1])), 5, (0, 0, 0), 1, cv2.LINE_AA)
    return Label(str(p.track_id), (float(uv[-1][0]), float(uv[-1][1])), colour)


def _draw_landmarks(img: np.ndarray, f: MapFrame, landmarks: Sequence[tuple[str, float, float]],
                    labels: list[Label]) -> None:
    for name, x, y in landmarks:
        q = f.px([x, y])[0]
        cv2.drawMarker(img, tuple(map(int, q)), (0, 0, 0), cv2.MARKER_TILTED_CROSS, 10, 2)
        labels.append(Label(str(name), (float(q[0]), float(q[1])), (0, 0, 0)))


def render_map(rows: Iterable[Any], cameras: Sequence[Any] = (), landmarks: Sequence[tuple[str, float, float]] = (),
               extent: tuple[float, float, float, float] | None = None, title: str = "",
               tail_s: float = TAIL_S, n_ellipses: int = N_ELLIPSES) -> np.ndarray:
    """Rows (TrackOutput or positions.csv dicts) -> (H, W, 3) BGR map image: the map area in a frame with tick
    labels and axis titles in metres, the title above, a legend below.

    ``extent`` = (x0, y0, x1, y1) metres; None = where the tracks (and landmarks) are + 1 m margin; cameras off it
    are drawn as an arrow at its edge. ``tail_s``: seconds at the end of each track drawn solid (the rest faint);
    ``n_ellipses``: 95 % ellipses per track.
    """
    paths = track_paths(rows)
    f = map_frame(crop_extent(paths, landmarks, cameras), extent)
    img = np.full((_TOP + f.H + _BOTTOM + _LEGEND_H, _LEFT + f.W + _RIGHT, 3), 255, np.uint8)
    area = img[_TOP:_TOP + f.H, _LEFT:_LEFT + f.W]  # a view: drawing on it draws on img
    posed = [c for c in cameras if c.has_pose]
    draw_footprints(area, f, posed)
    draw_grid_lines(area, f)
    labels: list[Label] = []
    on_map = [c for c in posed if inside(f, c.center[:2])]
    draw_cameras(area, f, on_map, labels)
    draw_camera_insets(area, f, [c for c in posed if not inside(f, c.center[:2])], labels)
    _draw_landmarks(area, f, landmarks, labels)
    track_labels = [draw_track(area, f, p, tail_s, n_ellipses) for p in paths]
    draw_labels(area, track_labels + labels, scale=0.5)
    draw_axes(img, f, _LEFT, _TOP)
    if title:
        cv2.putText(img, title, (_LEFT + 40, 22), _FONT, 0.55, (0, 0, 0), 1, cv2.LINE_AA)
    _draw_map_legend(img, len(paths), tail_s, n_ellipses)
    return img


def _draw_map_legend(img: np.ndarray, n_tracks: int, tail_s: float, n_ellipses: int) -> None:
    lines = (f"x right, y up; grid 1 m; {n_tracks} tracks: solid = last {tail_s:g} s, faint = earlier; "
             "hollow dot = start, filled = end",
             f"white dots = coasting (predicted); rings = 95 % ellipses at {n_ellipses} times per track; "
             "x = landmark; blue = camera and its view")
    h = img.shape[0]
    for i, line in enumerate(lines):
        cv2.putText(img, line, (8, h - _LEGEND_H + 18 + 20 * i), _FONT, 0.45, (0, 0, 0), 1, cv2.LINE_AA)


def write_png(path: str | Path, img: np.ndarray) -> Path:
    """Write a PNG atomically (temp file + rename)."""
    path = Path(path)
    ok, buf = cv2.imencode(".png", img)
    if not ok:
        raise InputError(f"{path}: cannot encode the PNG")
    write_bytes_atomic(path, buf.tobytes())
    return path


def write_map(path: str | Path, rows: Iterable[Any], cameras: Sequence[Any] = (),
              landmarks: Sequence[tuple[str, float, float]] = (), **kw: Any) -> Path:
    """Render and write the map PNG."""
    return write_png(path, render_map(rows, cameras, landmarks, **kw))
