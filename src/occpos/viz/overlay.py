"""Annotated video frames: skeletons, per-keypoint floor points, the estimate and its track id (OpenCV only).

Per person: the COCO-17 skeleton in the track's colour (grey while tentative/unmatched: no palette colour is near
that grey), each keypoint's bias-corrected floor point projected back into the image (small crosses, joined to the
keypoint by a thin line, both blended at 35 % so the person stays visible), the fused floor estimate (filled dot)
with its 2-sigma covariance ellipse drawn on the floor (never closer than 4 px outside the dot, so a small one
stays visible), and a label ``id  x, y m  speed m/s`` placed where it overlaps no other label. Coasting tracks (no
detection this frame) are drawn as a hollow circle with ``id?``. A legend line at the bottom says what is what.

:class:`VideoAnnotator` writes MJPG .avi frame by frame: an interrupted run leaves a file that players read up
to the last complete frame (an .mp4 without its final index is unreadable).
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from occpos.pose.schema import SKELETON
from occpos.viz.labels import Label, draw_labels, put_outlined, text_size

GREY = (160, 160, 160)  # tentative and unmatched detections
# 12 BGR colours cycled by track id (ids less than 12 apart never share one): Tableau blue, then each colour the
# farthest (CIELAB) from those before it among saturated ones of lightness 40-80; every pair is >= 41 CIE76
# units apart, each >= 40 from GREY (no greys, none that reads as an unconfirmed detection: tests/viz)
PALETTE = ((180, 119, 31), (0, 230, 0), (0, 0, 255), (254, 0, 255), (78, 167, 190), (148, 94, 230),
           (152, 190, 0), (255, 94, 54), (40, 85, 190), (0, 150, 74), (190, 78, 167), (255, 0, 127))
_MIN_CONF = 0.3  # keypoints drawn only above this confidence (as EstimateConfig.min_keypoint_conf's default)
_ELLIPSE_SIGMA = 2.0  # covariance ellipses drawn at 2 standard deviations
_ELLIPSE_POINTS = 24
_ANGLES = np.linspace(0, 2 * np.pi, _ELLIPSE_POINTS, endpoint=False)
_UNIT_CIRCLE = np.column_stack([np.cos(_ANGLES), np.sin(_ANGLES)])
_DOT_R = 5          # px: radius of the floor-position dot
_RING_MIN_PX = _DOT_R + 4  # px: the 2-sigma ring is drawn at least this far from the dot's centre
_LINE_ALPHA = 0.35  # opacity of the keypoint-to-floor lines and crosses (the person stays visible under them)
LEGEND = ("id  x, y m  speed | dot: floor position, ring: 2 sigma, faint +: keypoints on the floor | "
          "grey: unconfirmed | ?: coasting")


def track_colour(track_id: int) -> tuple[int, int, int]:
    """BGR colour of a track (grey for 0 / negative = tentative or unmatched)."""
    return PALETTE[(track_id - 1) % len(PALETTE)] if track_id > 0 else GREY


def ellipse_points(xy: np.ndarray, cov: np.ndarray, n_sigma: float = _ELLIPSE_SIGMA,
                   n: int = _ELLIPSE_POINTS) -> np.ndarray:
    """(2,) centre m, (2, 2) covariance m^2 -> (n, 2) floor points of the n_sigma ellipse."""
    w, v = np.linalg.eigh(np.asarray(cov, float))
    if n == _ELLIPSE_POINTS:
        unit = _UNIT_CIRCLE
    else:
        a = np.linspace(0, 2 * np.pi, n, endpoint=False)
        unit = np.column_stack([np.cos(a), np.sin(a)])
    circle = unit * (n_sigma * np.sqrt(np.maximum(w, 0)))
    return np.asarray(xy, float) + circle @ v.T


def _pt(uv: np.ndarray) -> tuple[int, int]:
    return int(round(float(uv[0]))), int(round(float(uv[1])))


def _finite(uv: np.ndarray) -> bool:
    return bool(np.all(np.isfinite(uv))) and bool(np.all(np.abs(uv) < 1e5))


def draw_skeleton(img: np.ndarray, keypoints: np.ndarray, colour: tuple[int, int, int],
                  min_conf: float = _MIN_CONF) -> None:
    """Draw (17, 3) keypoints (u, v, conf) px and the COCO skeleton in place."""
    ok = keypoints[:, 2] >= min_conf
    for a, b in SKELETON:
        if ok[a] and ok[b]:
            cv2.line(img, _pt(keypoints[a]), _pt(keypoints[b]), colour, 2, cv2.LINE_AA)
    for k in np.flatnonzero(ok):
        cv2.circle(img, _pt(keypoints[k]), 3, colour, -1, cv2.LINE_AA)


def ring_points(camera: Any, xy: np.ndarray, cov: np.ndarray, centre: np.ndarray,
                min_px: float = _RING_MIN_PX) -> np.ndarray:
    """(n, 2) image px of the 2-sigma floor ellipse around the (2,) px ``centre``, every point pushed out to at
    least ``min_px`` from it (a small ellipse stays visible around the dot); rows NaN where it does not project."""
    pts = ellipse_points(xy, cov)
    uv = camera.project(np.column_stack([pts, np.zeros(len(pts))]))
    d = uv - centre
    r = np.linalg.norm(d, axis=1)
    unit = np.where((r > 1e-9)[:, None], d / np.maximum(r, 1e-9)[:, None], _UNIT_CIRCLE)
    return centre + unit * np.maximum(r, min_px)[:, None]


def _draw_ring(img: np.ndarray, pts: np.ndarray, colour: tuple[int, int, int]) -> None:
    good = np.all(np.isfinite(pts), axis=1) & np.all(np.abs(pts) < 1e5, axis=1)
    if good.sum() >= 3:
        cv2.polylines(img, [np.round(pts[good]).astype(np.int32)], True, colour, 2, cv2.LINE_AA)


def draw_floor_polyline(img: np.ndarray, camera: Any, xy: np.ndarray, colour: tuple[int, int, int],
                        closed: bool = True, thickness: int = 1) -> None:
    """Project (N, 2) floor points (m, z = 0) and draw them as a polyline (the web console's video overlay)."""
    uv = camera.project(np.c_[xy, np.zeros(len(xy))])
    good = np.all(np.isfinite(uv), axis=1) & np.all(np.abs(uv) < 1e5, axis=1)
    if good.sum() >= 2:
        cv2.polylines(img, [np.round(uv[good]).astype(np.int32)], closed, colour, thickness, cv2.LINE_AA)


def _floor_segments(camera: Any, est: Any) -> np.ndarray:
    """(k, 2, 2) px: each keypoint (row 0) and its floor point projected into the image (row 1), finite only."""
    if est.floor_points is None:
        return np.empty((0, 2, 2))
    fp = np.asarray(est.floor_points, float)
    good = np.all(np.isfinite(fp), axis=1)
    uv = camera.project(np.column_stack([fp[good], np.zeros(good.sum())])) if good.any() else np.empty((0, 2))
    seg = np.stack([est.keypoints[good, :2], uv], axis=1)
    ok = np.all(np.isfinite(seg), axis=(1, 2)) & np.all(np.abs(seg) < 1e5, axis=(1, 2))
    return seg[ok]


def draw_faint_floor_lines(img: np.ndarray, camera: Any, estimates: list, colours: list) -> None:
    """Every estimate's keypoints joined to their floor points (a cross at each), blended at :data:`_LINE_ALPHA`
    into ``img`` within the lines' bounding box only (drawn first: skeletons and dots go on top, at full colour)."""
    segs = [(_floor_segments(camera, e), c) for e, c in zip(estimates, colours, strict=True)]
    segs = [(sg, c) for sg, c in segs if len(sg)]
    if not segs:
        return
    allp = np.concatenate([sg.reshape(-1, 2) for sg, _ in segs])
    h, w = img.shape[:2]
    x0, y0 = np.clip(np.floor(allp.min(axis=0)).astype(int) - 5, 0, [w, h])
    x1, y1 = np.clip(np.ceil(allp.max(axis=0)).astype(int) + 6, 0, [w, h])
    if x1 <= x0 or y1 <= y0:
        return
    sub = img[y0:y1, x0:x1]
    layer = sub.copy()
    for sg, colour in segs:
        for a, b in sg - [x0, y0]:
            cv2.line(layer, _pt(a), _pt(b), colour, 1, cv2.LINE_AA)
            cv2.drawMarker(layer, _pt(b), colour, cv2.MARKER_CROSS, 7, 1)
    cv2.addWeighted(layer, _LINE_ALPHA, sub, 1 - _LINE_ALPHA, 0, dst=sub)


def track_text(track_id: int, row: Any, coasting: bool = False) -> str:
    """The label beside a track: ``'3  4.2, 5.0 m  1.1 m/s'`` (id, floor x, y in m, speed in m/s; '?' after the id
    while coasting); the id alone without a row."""
    tid = f"{track_id}?" if coasting else str(track_id)
    if row is None:
        return tid
    return f"{tid}  {row.x:.1f}, {row.y:.1f} m  {row.speed:.1f} m/s"


def _draw_person(img: np.ndarray, camera: Any, est: Any, tid: int, row: Any) -> Label | None:
    """Skeleton, dot and 2-sigma ring of one estimate; its label (None while unconfirmed)."""
    colour = track_colour(tid)
    draw_skeleton(img, est.keypoints, colour)
    c = camera.project(np.append(est.xy, est.z))[0]
    if _finite(c):
        _draw_ring(img, ring_points(camera, est.xy, est.cov, c), colour)
        cv2.circle(img, _pt(c), _DOT_R, colour, -1, cv2.LINE_AA)
        cv2.circle(img, _pt(c), _DOT_R, (0, 0, 0), 1, cv2.LINE_AA)
    if tid <= 0:
        return None
    top = est.keypoints[est.keypoints[:, 2] >= _MIN_CONF]
    anchor = np.array([top[:, 0].mean(), top[:, 1].min()]) if len(top) else c
    return Label(track_text(tid, row), (float(anchor[0]), float(anchor[1])), colour) if _finite(anchor) else None


def _draw_coasting(img: np.ndarray, camera: Any, r: Any) -> Label | None:
    """A coasting track: hollow circle, 2-sigma ring; its label."""
    c = camera.project(np.array([r.x, r.y, r.z]))[0]
    if not _finite(c):
        return None
    colour = track_colour(r.track_id)
    _draw_ring(img, ring_points(camera, np.array([r.x, r.y]), r.cov, c, _RING_MIN_PX + 1), colour)
    cv2.circle(img, _pt(c), _DOT_R + 1, colour, 2, cv2.LINE_AA)
    return Label(track_text(r.track_id, r, coasting=True), (float(c[0]), float(c[1])), colour)


def _outlined(img: np.ndarray, text: str, org: tuple[int, int], scale: float) -> None:
    put_outlined(img, text, org, scale, (255, 255, 255), (0, 0, 0))


def legend_lines(text: str, width: int, scale: float = 0.45) -> list[str]:
    """``text``'s ' | '-separated parts, wrapped into lines that fit ``width`` px at ``scale``."""
    lines: list[str] = []
    for part in text.split(" | "):
        joined = f"{lines[-1]} | {part}" if lines else part
        if lines and text_size(joined, scale)[0] <= width:
            lines[-1] = joined
        else:
            lines.append(part)
    return lines


def _legend_onto(img: np.ndarray, text: str, scale: float) -> None:
    h, w = img.shape[:2]
    lines = legend_lines(text, w - 16, scale)
    step = text_size("Ag", scale)[1] + 4
    for i, line in enumerate(lines):
        _outlined(img, line, (8, h - 8 - step * (len(lines) - 1 - i)), scale)


@functools.lru_cache(maxsize=8)
def _legend_layers(w: int, h: int, text: str, scale: float) -> tuple[int, np.ndarray, np.ndarray]:
    """The legend drawn once per frame size, on black and on white: (top row, ink (n, w, 3), see-through (n, w, 3)),
    so that a frame's rows become ``ink + see_through * frame`` (exact: text drawing is affine in the background)."""
    black, white = np.zeros((h, w, 3), np.uint8), np.full((h, w, 3), 255, np.uint8)
    _legend_onto(black, text, scale)
    _legend_onto(white, text, scale)
    rows = np.flatnonzero(black.any(axis=(1, 2)) | (white != 255).any(axis=(1, 2)))
    if not len(rows):
        return 0, np.zeros((0, w, 3), np.float32), np.ones((0, w, 3), np.float32)
    top, bottom = int(rows.min()), int(rows.max()) + 1
    ink = black[top:bottom].astype(np.float32)
    return top, ink, (white[top:bottom].astype(np.float32) - ink) / 255.0


def draw_legend(img: np.ndarray, text: str = LEGEND, scale: float = 0.45) -> None:
    """The legend at the bottom of the frame, wrapped to the frame's width (one line on a wide frame); rendered
    once per frame size and composited (the text drawing cost ~3 ms a frame)."""
    top, ink, through = _legend_layers(img.shape[1], img.shape[0], text, scale)
    strip = img[top:top + len(ink)]
    strip[:] = np.clip(ink + through * strip + 0.5, 0, 255).astype(np.uint8)


def annotate(image: np.ndarray, camera: Any, result: Any, label: str = "") -> np.ndarray:
    """Annotated copy of a frame. ``result`` is a :class:`occpos.track.stage.FrameResult`."""
    img = image.copy()
    rows = {r.track_id: r for r in result.rows}
    draw_faint_floor_lines(img, camera, result.estimates, [track_colour(t) for t in result.track_ids])
    labels = [_draw_person(img, camera, est, tid, rows.get(tid))
              for est, tid in zip(result.estimates, result.track_ids, strict=True)]
    estimated = set(result.people_index)
    for j, person in enumerate(result.people):  # detections that gave no estimate
        if j not in estimated:
            draw_skeleton(img, person.keypoints, GREY)
    labels += [_draw_coasting(img, camera, r) for r in result.rows if r.predicted]
    draw_labels(img, [lb for lb in labels if lb is not None], scale=0.5, halo=(0, 0, 0))
    text = label or f"frame {result.frame}  t={result.time:.2f}s  tracks {len(result.rows)}"
    _outlined(img, text, (8, 22), 0.6)
    draw_legend(img)
    return img


class VideoAnnotator:
    """Write annotated frames to an MJPG .avi as they come (``write(img)``; ``close()``)."""

    def __init__(self, path: str | Path, fps: float, size: tuple[int, int]) -> None:
        self.path = Path(path)
        self.size = (int(size[0]), int(size[1]))
        fourcc = cv2.VideoWriter.fourcc(*"MJPG")
        rate = float(fps) if fps and fps > 0 else 10.0
        vw = cv2.VideoWriter(str(self.path), fourcc, rate, self.size)
        if not vw.isOpened():
            from occpos.errors import InputError

            raise InputError(f"{self.path}: cannot open a video writer (MJPG .avi)")
        self._vw: cv2.VideoWriter | None = vw
        self.frames = 0

    def write(self, img: np.ndarray) -> None:
        if self._vw is None:
            raise ValueError(f"{self.path}: the video writer is closed")
        if (img.shape[1], img.shape[0]) != self.size:
            img = cv2.resize(img, self.size)
        self._vw.write(img)
        self.frames += 1

    def close(self) -> None:
        if self._vw is not None:
            self._vw.release()
            self._vw = None

    def __enter__(self) -> VideoAnnotator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
