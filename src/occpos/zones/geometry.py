"""Distance from floor points to zone polygons, vectorised over people x zones x edges (NumPy, no Python loops).

The polygons of all zones are packed into one (Zn, E) edge array (E = the most edges of any zone); a shorter
polygon is padded with zero-length edges at its first vertex, which change neither the nearest distance (the
vertex is on the boundary) nor the even-odd inside test (a zero-length edge crosses no ray).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PolygonSet:
    """Edges of Zn polygons, (Zn, E) each: edge k of zone z runs from (ax, ay) m along (ex, ey) m;
    ``inv_len2`` = 1 / |e|^2 (1/m^2, 0 for a padding edge), ``dx_dy`` = ex / ey (0 for a horizontal edge)."""

    ax: np.ndarray
    ay: np.ndarray
    ex: np.ndarray
    ey: np.ndarray
    inv_len2: np.ndarray
    dx_dy: np.ndarray

    @classmethod
    def from_polygons(cls, polygons: Sequence[np.ndarray]) -> PolygonSet:
        """Polygons, each (V_z, 2) m (closed implicitly: the last vertex joins the first) -> the padded set."""
        n_edges = max(len(p) for p in polygons)
        a = np.empty((len(polygons), n_edges, 2))
        b = np.empty_like(a)
        for z, poly in enumerate(polygons):  # once, at load time
            p = np.asarray(poly, dtype=float)[:, :2]
            a[z] = p[0]
            b[z] = p[0]
            a[z, :len(p)] = p
            b[z, :len(p)] = np.roll(p, -1, axis=0)
        e = b - a
        len2 = np.sum(e * e, axis=-1)
        inv_len2 = np.divide(1.0, len2, out=np.zeros_like(len2), where=len2 > 0)
        dx_dy = np.divide(e[..., 0], e[..., 1], out=np.zeros_like(len2), where=e[..., 1] != 0)
        return cls(a[..., 0], a[..., 1], e[..., 0], e[..., 1], inv_len2, dx_dy)

    def placed(self, poses: np.ndarray) -> PolygonSet:
        """Each zone's edges moved by its pose, (Zn, 3) [x m, y m, heading rad] (identity: [0, 0, 0]): world =
        R(heading) local + (x, y), for all zones and edges at once (edge lengths, so ``inv_len2``, are kept)."""
        c, s = np.cos(poses[:, 2, None]), np.sin(poses[:, 2, None])
        ax = c * self.ax - s * self.ay + poses[:, 0, None]
        ay = s * self.ax + c * self.ay + poses[:, 1, None]
        ex, ey = c * self.ex - s * self.ey, s * self.ex + c * self.ey
        dx_dy = np.divide(ex, ey, out=np.zeros_like(ex), where=ey != 0)
        return PolygonSet(ax, ay, ex, ey, self.inv_len2, dx_dy)


@dataclass(frozen=True)
class Nearest:
    """Points to polygons: ``d`` (P, Zn) m, 0 inside or on the boundary; ``u`` (P, Zn, 2) the unit vector from
    the point toward its nearest polygon point (NaN where d == 0: every direction is as near)."""

    d: np.ndarray
    u: np.ndarray


def nearest(polys: PolygonSet, points: np.ndarray) -> Nearest:
    """(P, 2) m floor points -> :class:`Nearest` to each of the Zn polygons (P = 0 gives (0, Zn) arrays)."""
    pts = np.asarray(points, dtype=float)
    rx = pts[:, 0, None, None] - polys.ax                            # (P, Zn, E) point relative to edge start
    ry = pts[:, 1, None, None] - polys.ay
    # t = clip(((p - a) . e) / |e|^2, 0, 1): the nearest point of each edge is a + t e (padding edge: t = 0)
    t = np.minimum(np.maximum((rx * polys.ex + ry * polys.ey) * polys.inv_len2, 0.0), 1.0)
    qx = t * polys.ex - rx                                           # point -> nearest point of the edge
    qy = t * polys.ey - ry
    dist2 = qx * qx + qy * qy
    n_p, n_z, n_e = dist2.shape
    k = np.argmin(dist2, axis=2).ravel() + n_e * np.arange(n_p * n_z)  # flat index of the nearest edge
    dmin = np.sqrt(dist2.ravel()[k]).reshape(n_p, n_z)
    # even-odd rule on a ray toward +x: edges that straddle the point's y and cross it to the right
    straddle = (ry < 0) != (ry < polys.ey)                           # a_y > p_y differs from b_y > p_y
    crossing = straddle & (rx < ry * polys.dx_dy)                    # p_x < a_x + (p_y - a_y) ex / ey
    inside = (np.count_nonzero(crossing, axis=2) & 1).astype(bool)
    d = np.where(inside, 0.0, dmin)
    scale = np.divide(1.0, d, out=np.full_like(d, np.nan), where=d > 0)
    u = np.stack([qx.ravel()[k].reshape(n_p, n_z) * scale, qy.ravel()[k].reshape(n_p, n_z) * scale], axis=-1)
    return Nearest(d=d, u=u)


def _orient(ax: np.ndarray, ay: np.ndarray, bx: np.ndarray, by: np.ndarray, cx: np.ndarray,
            cy: np.ndarray) -> np.ndarray:
    """Sign of the cross product (b - a) x (c - a): +1 left turn, -1 right turn, 0 collinear."""
    return np.sign((bx - ax) * (cy - ay) - (by - ay) * (cx - ax))


def _crossing_edges(poly: np.ndarray) -> tuple[int, int] | None:
    """The first pair (i, j) of non-adjacent edges of the (V, 2) polygon that touch or cross, else None."""
    a, b = poly, np.roll(poly, -1, axis=0)
    n = len(poly)
    i, j = np.triu_indices(n, k=2)
    keep = (j - i) % n != n - 1                                       # edges n-1 and 0 are adjacent too
    i, j = i[keep], j[keep]
    o1 = _orient(a[i, 0], a[i, 1], b[i, 0], b[i, 1], a[j, 0], a[j, 1])
    o2 = _orient(a[i, 0], a[i, 1], b[i, 0], b[i, 1], b[j, 0], b[j, 1])
    o3 = _orient(a[j, 0], a[j, 1], b[j, 0], b[j, 1], a[i, 0], a[i, 1])
    o4 = _orient(a[j, 0], a[j, 1], b[j, 0], b[j, 1], b[i, 0], b[i, 1])
    lo_i, hi_i = np.minimum(a[i], b[i]), np.maximum(a[i], b[i])
    lo_j, hi_j = np.minimum(a[j], b[j]), np.maximum(a[j], b[j])
    boxes = np.all((lo_i <= hi_j) & (lo_j <= hi_i), axis=1)           # decides the collinear case
    hit = np.flatnonzero((o1 * o2 <= 0) & (o3 * o4 <= 0) & boxes)
    return (int(i[hit[0]]), int(j[hit[0]])) if hit.size else None


def polygon_problem(poly: np.ndarray) -> str:
    """Why the (V, 2) m polygon cannot be a zone ('' when it can): repeated vertices, zero area, crossing edges."""
    nxt = np.roll(poly, -1, axis=0)
    same = np.flatnonzero(np.all(poly == nxt, axis=1))
    if same.size:
        k = int(same[0])
        return f"vertices {k} and {(k + 1) % len(poly)} are the same point {poly[k].tolist()}"
    pair = _crossing_edges(poly)
    if pair is not None:
        return (f"edges {pair[0]} and {pair[1]} cross or touch (edge k joins vertex k to the next one); "
                "give a simple polygon")
    area = 0.5 * float(np.sum(poly[:, 0] * nxt[:, 1] - nxt[:, 0] * poly[:, 1]))
    if not abs(area) > 0:
        return "the polygon has zero area (all vertices on one line)"
    return ""
