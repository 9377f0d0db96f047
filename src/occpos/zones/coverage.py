"""Which part of each zone's surroundings the cameras see: the calibration-time 'coverage' fault cause.

A zone's decision is only as good as the floor the cameras see around it: a person approaching through a blind
strip would never reach the protective distance in the data. For every zone the floor within ``reach`` metres of
its polygon (the polygon itself included) is sampled on a square grid of ``step`` m; a sample is **seen** by a
camera when the floor point (z = 0) projects in front of the camera and inside its image (``margin_px`` pixels
inside the border, so a person standing there has their feet in view). Computed once, from the calibrations
(:class:`occpos.camera.model.Camera`), vectorised over the samples; the live layer then asks, at the
separation distance in use, whether any sample within S + warning_margin is seen by no camera
(:meth:`ZoneCoverage.blind`).

This is a geometric check of the fields of view only: occluders (machines, shelves) are not modelled, so a fully
'covered' band can still hide a person behind an obstacle (docs/zones_outputs.md).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from occpos.camera.model import Camera
from occpos.zones.geometry import PolygonSet, nearest
from occpos.zones.spec import Zone

MAX_SAMPLES = 200_000  # per zone: a finer step is coarsened to this many grid points (memory, start-up time)


@dataclass(frozen=True)
class ZoneCoverage:
    """One zone's band samples: ``xy`` (M, 2) m, ``d`` (M,) m from the polygon (0 inside), ``seen_by`` (M, C)
    bool per camera (``cameras`` names, C of them)."""

    zone: str
    xy: np.ndarray
    d: np.ndarray
    seen_by: np.ndarray
    cameras: tuple[str, ...]

    @property
    def covering(self) -> tuple[str, ...]:
        """The cameras that see at least one sample of the band (the zone's 'covering' cameras)."""
        any_seen = np.asarray(self.seen_by.any(axis=0), bool)
        return tuple(c for k, c in enumerate(self.cameras) if any_seen[k])

    def blind(self, reach: float) -> tuple[float, np.ndarray | None]:
        """(share of the samples within ``reach`` m that no camera sees, 0..1; one such sample (2,) m or None)."""
        near = self.d <= reach
        if not near.any():
            return 0.0, None
        unseen = near & ~self.seen_by.any(axis=1)
        k = np.flatnonzero(unseen)
        return float(unseen.sum() / near.sum()), (self.xy[k[0]] if k.size else None)


def band_samples(polygon: np.ndarray, reach: float, step: float) -> tuple[np.ndarray, np.ndarray]:
    """Grid points ``step`` m apart within ``reach`` m of the (V, 2) m polygon -> ((M, 2) m, (M,) m distance).

    The grid covers the polygon's bounding box grown by ``reach`` and includes its far edges; ``step`` grows
    when the grid would exceed :data:`MAX_SAMPLES` points."""
    lo, hi = polygon.min(axis=0) - reach, polygon.max(axis=0) + reach
    span = hi - lo
    step = max(step, float(np.sqrt(span[0] * span[1] / MAX_SAMPLES)))
    nx, ny = (np.ceil(span / step).astype(int) + 1)
    gx, gy = np.meshgrid(np.linspace(lo[0], hi[0], nx), np.linspace(lo[1], hi[1], ny))
    pts = np.column_stack([gx.ravel(), gy.ravel()])
    d = nearest(PolygonSet.from_polygons([polygon]), pts).d[:, 0]
    keep = d <= reach
    return pts[keep], d[keep]


def seen(camera: Camera, xy: np.ndarray, margin_px: float = 0.0) -> np.ndarray:
    """(M, 2) m floor points -> (M,) bool: the point (z = 0) is in front of ``camera`` and inside its image,
    ``margin_px`` pixels inside the border."""
    pts = np.column_stack([xy, np.zeros(len(xy))])
    uv = camera.project(pts)                                          # NaN behind the camera
    ok = np.isfinite(uv).all(axis=1)
    inside = camera.in_image(np.where(ok[:, None], uv, 0.0), margin=-float(margin_px))
    return ok & inside


def zone_coverage(zones: Sequence[Zone], reach: Sequence[float], cameras: Sequence[Camera], step: float,
                  margin_px: float = 0.0) -> list[ZoneCoverage]:
    """Every zone's band (``reach[z]`` m: the largest S + warning_margin the live layer may use) and which
    ``cameras`` see each sample (once, at start)."""
    out = []
    for zone, r in zip(zones, reach, strict=True):  # once per zone at start; the samples are vectorised
        xy, d = band_samples(zone.polygon, float(r), step)
        seen_by = (np.column_stack([seen(c, xy, margin_px) for c in cameras]) if cameras
                   else np.zeros((len(xy), 0), bool))
        out.append(ZoneCoverage(zone.name, xy, d, seen_by, tuple(c.name for c in cameras)))
    return out
