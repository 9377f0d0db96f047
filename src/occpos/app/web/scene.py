"""``/api/scene``: what the page draws once (cameras with their view, zones, the map's extent), in metres.

Each camera: position (x, y, z m), yaw (deg, the optical axis' direction on the floor, atan2 in world axes),
horizontal field of view (deg) and its floor coverage (the image border back-projected onto z = 0, cut at
``web.map_range`` m: :func:`occpos.viz.floor_map.view_footprint`). Zones: polygon (V, 2) m, warning margin m
and the separation distance S in use (m). The extent (x0, y0, x1, y1) m covers the coverages, the cameras and
every zone grown by S + warning margin, plus a 0.5 m border.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from occpos.camera.model import Camera
from occpos.viz.floor_map import view_footprint
from occpos.viz.overlay import PALETTE

FORMAT = "occpos-scene/1"
BORDER_M = 0.5
DEFAULT_EXTENT = (-5.0, -5.0, 5.0, 5.0)  # m, when there is nothing to frame (no camera file, no zones)


def _r(v: Any, nd: int = 4) -> Any:
    return np.round(np.asarray(v, float), nd).tolist()


def camera_json(cam: Camera, map_range: float) -> dict[str, Any]:
    """One posed camera: position m, yaw and horizontal field of view deg, floor coverage (M, 2) m."""
    c, axis = cam.center, cam.optical_axis
    return {"name": cam.name, "position": _r(c), "yaw_deg": round(math.degrees(math.atan2(axis[1], axis[0])), 3),
            "hfov_deg": round(float(cam.fov_deg[0]), 3), "coverage": _r(view_footprint(cam, max_range=map_range))}


def zone_json(zone: Any) -> dict[str, Any]:
    return {"name": zone.name, "polygon": _r(zone.polygon), "warning_margin": float(zone.warning_margin)}


def extent(cameras: list[dict[str, Any]], zones: list[dict[str, Any]], separation: float) -> list[float]:
    """(x0, y0, x1, y1) m around the coverages, camera positions and grown zones."""
    pts = [np.asarray(c["coverage"], float).reshape(-1, 2) for c in cameras]
    pts += [np.asarray(c["position"], float)[None, :2] for c in cameras]
    boxes = []
    for z in zones:
        poly = np.asarray(z["polygon"], float)
        grow = separation + z["warning_margin"]
        boxes.append(np.r_[poly.min(axis=0) - grow, poly.max(axis=0) + grow].reshape(2, 2))
    allp = np.concatenate(pts + boxes) if pts or boxes else np.array(DEFAULT_EXTENT).reshape(2, 2)
    lo, hi = allp.min(axis=0) - BORDER_M, allp.max(axis=0) + BORDER_M
    return _r([lo[0], lo[1], hi[0], hi[1]], 3)


def scene_json(cameras: list[Camera], zones: Any, trail_s: float, map_range: float) -> dict[str, Any]:
    """The scene object; ``zones`` is the zone live consumer or None."""
    cams = [camera_json(c, map_range) for c in cameras if c.has_pose]
    zf = getattr(zones, "zone_file", None)
    zs = [zone_json(z) for z in zf.zones] if zf is not None else []
    s = float(zones.separation_in_use()) if zf is not None else 0.0
    rgb = [f"#{r:02x}{g:02x}{b:02x}" for b, g, r in PALETTE]  # the overlay's BGR palette as CSS colours
    return {"format": FORMAT, "cameras": cams, "zones": zs, "separation": round(s, 4),
            "extent": extent(cams, zs, s), "trail_s": trail_s, "palette": rgb}
