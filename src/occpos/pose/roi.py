"""Regions of interest: parsed from the command line, or derived from a calibrated camera and a floor area.

The automatic ROI is the image region that can contain a person 0 to ``max_height`` metres tall standing in the
floor area: the bounding box of the projection of the box ``floor area x [0, max_height]``. Its 12 edges are
sampled (lens distortion bends straight edges), points beyond the lens model's valid range are clamped to it
(a polynomial distortion model folds far-out points back into the image), and the result is clipped to the image.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from occpos.errors import InputError

if TYPE_CHECKING:
    from occpos.camera.model import Camera

DEFAULT_MAX_HEIGHT = 2.2  # m: issue 3 (people 0-2.2 m tall); HeightConfig.max_height uses the same bound
EDGE_SAMPLES = 64  # points per box edge: < 1 px spacing error for PETS-like views (measured in tests)
NEAR_Z = 0.05  # m: samples closer than this to the camera plane count as behind the camera


def _numbers(text: str | Sequence[float], n: int, what: str) -> list[float]:
    try:
        vals = [float(v) for v in (text.split(",") if isinstance(text, str) else text)]
    except (TypeError, ValueError):
        raise InputError(f"{what}: expected {n} comma-separated numbers x0,y0,x1,y1, got {text!r}") from None
    if len(vals) != n or not all(np.isfinite(vals)):
        raise InputError(f"{what}: expected {n} comma-separated numbers x0,y0,x1,y1, got {text!r}")
    return vals


def parse_roi(text: str | Sequence[float], what: str = "--roi") -> tuple[int, int, int, int]:
    """'x0,y0,x1,y1' pixels (x1, y1 exclusive) -> ints, with x1 > x0 and y1 > y0."""
    x0, y0, x1, y1 = (int(round(v)) for v in _numbers(text, 4, what))
    if x1 <= x0 or y1 <= y0 or x0 < 0 or y0 < 0:
        raise InputError(f"{what}: expected 0 <= x0 < x1 and 0 <= y0 < y1 pixels, got {x0},{y0},{x1},{y1}")
    return x0, y0, x1, y1


def parse_floor_area(text: str | Sequence[float], what: str = "--floor-area") -> tuple[float, float, float, float]:
    """'x0,y0,x1,y1' metres on the floor -> floats with x1 > x0 and y1 > y0."""
    x0, y0, x1, y1 = _numbers(text, 4, what)
    if x1 <= x0 or y1 <= y0:
        raise InputError(f"{what}: expected x0 < x1 and y0 < y1 metres, got {x0},{y0},{x1},{y1}")
    return x0, y0, x1, y1


def clip_roi(roi: Sequence[int], size: tuple[int, int], what: str = "roi") -> tuple[int, int, int, int]:
    """Clip (x0, y0, x1, y1) to a (w, h) image; an empty result is an InputError."""
    w, h = size
    x0, y0 = max(int(roi[0]), 0), max(int(roi[1]), 0)
    x1, y1 = min(int(roi[2]), w), min(int(roi[3]), h)
    if x1 - x0 < 2 or y1 - y0 < 2:
        raise InputError(f"{what} {tuple(int(v) for v in roi)}: does not overlap the {w}x{h} px image")
    return x0, y0, x1, y1


def box_edge_points(floor_area: Sequence[float], max_height: float, n: int = EDGE_SAMPLES) -> np.ndarray:
    """(12 * n, 3) world points sampled along the 12 edges of ``floor_area x [0, max_height]`` (metres)."""
    x0, y0, x1, y1 = (float(v) for v in floor_area)
    corners = np.array([[x, y, z] for z in (0.0, max_height) for x, y in ((x0, y0), (x1, y0), (x1, y1), (x0, y1))])
    edges = np.array([(0, 1), (1, 2), (2, 3), (3, 0), (4, 5), (5, 6), (6, 7), (7, 4),
                      (0, 4), (1, 5), (2, 6), (3, 7)])
    t = np.linspace(0.0, 1.0, n)[None, :, None]
    a, b = corners[edges[:, 0]][:, None, :], corners[edges[:, 1]][:, None, :]
    return (a + t * (b - a)).reshape(-1, 3)


def _valid_radius(camera: Camera) -> float:
    """Largest normalised radius inside the image's undistorted footprint, +2 % (where distortion is valid)."""
    w, h = camera.image_size
    s = np.linspace(0.0, 1.0, 17)
    border = np.concatenate([np.c_[s * (w - 1), np.zeros_like(s)], np.c_[s * (w - 1), np.full_like(s, h - 1)],
                             np.c_[np.zeros_like(s), s * (h - 1)], np.c_[np.full_like(s, w - 1), s * (h - 1)]])
    n = camera.undistort(border)
    return float(np.nanmax(np.hypot(n[:, 0], n[:, 1]))) * 1.02


def _area_in_view(camera: Camera, area: Sequence[float], max_height: float) -> bool:
    """Whether rays of a pixel grid hit the area at Z = 0 or Z = max_height (area larger than the view)."""
    w, h = camera.image_size
    gu, gv = np.meshgrid(np.linspace(0, w - 1, 16), np.linspace(0, h - 1, 12))
    uv = np.c_[gu.ravel(), gv.ravel()]
    for z in (0.0, max_height):
        p = camera.backproject(uv, z)
        ok = np.isfinite(p[:, 0]) & (p[:, 0] >= area[0]) & (p[:, 0] <= area[2]) & (p[:, 1] >= area[1]) \
            & (p[:, 1] <= area[3])
        if ok.any():
            return True
    return False


def auto_roi(camera: Camera, floor_area: Sequence[float], max_height: float = DEFAULT_MAX_HEIGHT,
             margin_px: int = 16) -> tuple[int, int, int, int]:
    """(x0, y0, x1, y1) pixels (x1, y1 exclusive) that can contain a person standing in ``floor_area``.

    Args:
        camera: posed camera (extrinsics required).
        floor_area: (x0, y0, x1, y1) metres on the floor plane Z = 0.
        max_height: tallest person in metres (top of the box).
        margin_px: pixels added on every side before clipping to the image.

    Raises:
        InputError: the area is not visible in the image, or the camera has no pose.
    """
    import cv2

    x0, y0, x1, y1 = parse_floor_area(floor_area, "floor_area")
    if not max_height > 0:
        raise InputError(f"auto ROI: max_height must be > 0 m, got {max_height}")
    w, h = camera.image_size
    pts = box_edge_points((x0, y0, x1, y1), max_height)
    pc = camera.world_to_camera(pts)  # (N, 3) camera frame; raises InputError without extrinsics
    if np.any(pc[:, 2] < NEAR_Z):
        if not np.any(pc[:, 2] >= NEAR_Z):
            raise InputError(f"auto ROI: floor area {x0},{y0},{x1},{y1} m is behind camera {camera.name}")
        # Part of the box reaches behind the camera: its image is unbounded; use the whole frame.
        return 0, 0, w, h
    nrm = pc[:, :2] / pc[:, 2:3]
    r = np.hypot(nrm[:, 0], nrm[:, 1])
    rmax = _valid_radius(camera)
    far = r > rmax
    nrm[far] *= (rmax / r[far])[:, None]  # clamp to the distortion model's valid disc (outside the image)
    obj = np.c_[nrm, np.ones(len(nrm))].reshape(-1, 1, 3)
    uv, _ = cv2.projectPoints(obj, np.zeros(3), np.zeros(3), camera.K, camera.dist)
    uv = uv.reshape(-1, 2)
    if not camera.in_image(uv).any() and not _area_in_view(camera, (x0, y0, x1, y1), max_height):
        raise InputError(f"auto ROI: floor area {x0},{y0},{x1},{y1} m is not visible in camera {camera.name} "
                         f"({w}x{h} px)")
    lo = np.floor(uv.min(axis=0)) - margin_px
    hi = np.ceil(uv.max(axis=0)) + 1 + margin_px
    return (int(max(lo[0], 0)), int(max(lo[1], 0)), int(min(hi[0], w)), int(min(hi[1], h)))


def resolve_roi(size: tuple[int, int], roi: Sequence[float] | str | None = None, camera: Camera | None = None,
                floor_area: Sequence[float] | str | None = None, max_height: float = DEFAULT_MAX_HEIGHT,
                margin_px: int = 16) -> tuple[int, int, int, int] | None:
    """The ROI to use for (w, h) frames: an explicit ``roi`` wins, else ``auto_roi`` from camera + floor area.

    None when neither is given (whole frame). A floor area without a camera is an InputError.
    """
    if roi is not None and len(roi) > 0:
        return clip_roi(parse_roi(roi), size, "roi")
    if floor_area is not None and len(floor_area) > 0:
        if camera is None:
            raise InputError("floor area given without a camera: pass --camera CAM.yaml (needed to find the ROI)")
        return auto_roi(camera, parse_floor_area(floor_area), max_height, margin_px)
    return None
