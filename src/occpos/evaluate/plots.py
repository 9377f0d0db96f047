"""PNG plots of the evaluation, drawn with OpenCV (matplotlib is not a dependency).

Top-down maps use world metres with +y up on the page; time plots have labelled axes and ticks.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

# BGR track colours, the map's (occpos.viz.overlay.PALETTE, not importable here): no grey, which is the truth's
PALETTE = [(180, 119, 31), (0, 230, 0), (0, 0, 255), (254, 0, 255), (78, 167, 190), (148, 94, 230),
           (152, 190, 0), (255, 94, 54), (40, 85, 190), (0, 150, 74), (190, 78, 167), (255, 0, 127)]
_FONT = 0  # cv2.FONT_HERSHEY_SIMPLEX


def _nice_step(span: float, n: int = 6) -> float:
    raw = max(span, 1e-9) / n
    p = 10 ** math.floor(math.log10(raw))
    for m in (1, 2, 2.5, 5, 10):
        if raw <= m * p:
            return m * p
    return 10 * p


class Panel:
    """A plot area on an image: data limits -> pixel rectangle, with ticks and labels."""

    def __init__(self, img: np.ndarray, rect: tuple[int, int, int, int], xlim: tuple[float, float],
                 ylim: tuple[float, float], xlabel: str = "", ylabel: str = "", title: str = "",
                 equal: bool = False) -> None:
        import cv2

        self.img, self.cv2 = img, cv2
        x0, y0, x1, y1 = rect
        (a, b), (c, d) = xlim, ylim
        if b - a <= 0:
            a, b = a - 0.5, b + 0.5
        if d - c <= 0:
            c, d = c - 0.5, d + 0.5
        if equal:  # same metres per pixel on both axes
            sx, sy = (x1 - x0) / (b - a), (y1 - y0) / (d - c)
            s = min(sx, sy)
            cx, cy = (a + b) / 2, (c + d) / 2
            a, b = cx - (x1 - x0) / s / 2, cx + (x1 - x0) / s / 2
            c, d = cy - (y1 - y0) / s / 2, cy + (y1 - y0) / s / 2
        self.rect, self.xlim, self.ylim = rect, (a, b), (c, d)
        cv2.rectangle(img, (x0, y0), (x1, y1), (0, 0, 0), 1)
        for v in np.arange(math.ceil(a / _nice_step(b - a)) * _nice_step(b - a), b + 1e-9, _nice_step(b - a)):
            px = int(round(self.px(v, c)[0]))
            cv2.line(img, (px, y0), (px, y1), (225, 225, 225), 1)
            cv2.putText(img, f"{v:g}", (px - 12, y1 + 18), _FONT, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
        for v in np.arange(math.ceil(c / _nice_step(d - c)) * _nice_step(d - c), d + 1e-9, _nice_step(d - c)):
            py = int(round(self.px(a, v)[1]))
            cv2.line(img, (x0, py), (x1, py), (225, 225, 225), 1)
            cv2.putText(img, f"{v:g}", (x0 - 48, py + 4), _FONT, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
        cv2.rectangle(img, (x0, y0), (x1, y1), (0, 0, 0), 1)
        cv2.putText(img, xlabel, ((x0 + x1) // 2 - 4 * len(xlabel), y1 + 38), _FONT, 0.5, (0, 0, 0), 1,
                    cv2.LINE_AA)
        cv2.putText(img, ylabel, (max(x0 - 60, 2), y0 - 8), _FONT, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
        cv2.putText(img, title, (x0 + 4, y0 - 26), _FONT, 0.6, (0, 0, 0), 1, cv2.LINE_AA)

    def px(self, x: float | np.ndarray, y: float | np.ndarray) -> tuple:
        x0, y0, x1, y1 = self.rect
        (a, b), (c, d) = self.xlim, self.ylim
        return x0 + (np.asarray(x) - a) / (b - a) * (x1 - x0), y1 - (np.asarray(y) - c) / (d - c) * (y1 - y0)

    def line(self, x: np.ndarray, y: np.ndarray, color: tuple, thickness: int = 1, gap: float | None = None
             ) -> None:
        """Polyline; breaks where consecutive x differ by more than ``gap`` or values are NaN."""
        x, y = np.asarray(x, float), np.asarray(y, float)
        if x.size == 0:
            return
        u, v = self.px(x, y)
        brk = ~np.isfinite(u) | ~np.isfinite(v)
        seg_id = np.cumsum(np.r_[True, (np.diff(x) > gap) if gap else np.zeros(len(x) - 1, bool)] | brk)
        for s in np.unique(seg_id[~brk]):
            m = (seg_id == s) & ~brk
            pts = np.c_[u[m], v[m]].round().astype(np.int32).reshape(-1, 1, 2)
            self.cv2.polylines(self.img, [pts], False, color, thickness, self.cv2.LINE_AA)

    def points(self, x: np.ndarray, y: np.ndarray, color: tuple, r: int = 3) -> None:
        u, v = self.px(np.asarray(x, float), np.asarray(y, float))
        for a, b in zip(u, v, strict=True):
            if np.isfinite(a) and np.isfinite(b):
                self.cv2.circle(self.img, (int(round(a)), int(round(b))), r, color, -1, self.cv2.LINE_AA)

    def text(self, x: float, y: float, s: str, color: tuple = (0, 0, 0), dx: int = 6, dy: int = -6) -> None:
        u, v = self.px(x, y)
        self.cv2.putText(self.img, s, (int(u) + dx, int(v) + dy), _FONT, 0.45, color, 1, self.cv2.LINE_AA)


def _save(img: np.ndarray, path: Path) -> Path:
    import cv2

    path = Path(path)
    tmp = path.with_name(path.stem + ".tmp" + path.suffix)
    cv2.imwrite(str(tmp), img)
    tmp.replace(path)
    return path


def _limits(*arrays: np.ndarray, pad: float = 0.5) -> tuple[float, float]:
    vals = np.concatenate([np.asarray(a, float).ravel() for a in arrays if np.size(a)] or [np.zeros(1)])
    vals = vals[np.isfinite(vals)]
    if vals.size == 0:
        return (0.0, 1.0)
    return float(vals.min() - pad), float(vals.max() + pad)


_LABEL_RINGS = (6, 14, 24, 38, 56, 80)  # px from the anchor at which a label is tried, nearest first
_LABEL_DIRS = np.radians([-30, 30, 0, 180, -90, 90, -150, 150])


def free_spot(anchor: tuple[float, float], size: tuple[int, int], taken: np.ndarray,
              bounds: tuple[int, int, int, int]) -> np.ndarray | None:
    """(4,) px box (x0, y0, x1, y1) of a (w, h) label near ``anchor`` clear of the ``taken`` (M, 4) boxes (2 px
    apart) and inside ``bounds``, trying rings of :data:`_LABEL_RINGS` px in 8 directions; None if there is none."""
    w, h = size
    r = np.repeat(_LABEL_RINGS, len(_LABEL_DIRS)).astype(float)
    c, s = np.cos(np.tile(_LABEL_DIRS, len(_LABEL_RINGS))), np.sin(np.tile(_LABEL_DIRS, len(_LABEL_RINGS)))
    x0 = anchor[0] + c * r + (c - 1) * w / 2   # the box's side nearest the anchor at distance r
    y0 = anchor[1] + s * r + (s - 1) * h / 2
    boxes = np.c_[x0, y0, x0 + w, y0 + h]
    ok = (x0 >= bounds[0]) & (y0 >= bounds[1]) & (x0 + w <= bounds[2]) & (y0 + h <= bounds[3])
    if len(taken):
        t = taken[None, :, :]
        b = boxes[:, None, :]
        hit = (b[..., 0] < t[..., 2] + 2) & (t[..., 0] < b[..., 2] + 2) & (b[..., 1] < t[..., 3] + 2) \
            & (t[..., 1] < b[..., 3] + 2)
        ok &= ~hit.any(axis=1)
    return boxes[int(np.argmax(ok))] if ok.any() else None


def landmark_labels(res: dict, p: Panel, scale: float = 0.45) -> list[tuple[str, tuple, np.ndarray, np.ndarray]]:
    """The landmark plot's labels, (text, colour, (4,) px box, (2,) px anchor) each, placed clear of one another
    and of the landmark markers: every landmark's id (black), then every visit's error (red; a landmark visited
    several times gets one per visit). A label with no free spot within 80 px is left out."""
    import cv2

    marks = [(k, p.px(v[0], v[1])) for k, v in res["landmarks"].items()]
    taken = np.array([[u - 8, w - 8, u + 8, w + 8] for _, (u, w) in marks], float).reshape(-1, 4)
    todo = [(str(k), (0, 0, 0), uv) for k, uv in marks]
    todo += [(f"{r['error']:.3f} m", (40, 40, 200), p.px(r["truth_x"], r["truth_y"])) for r in res["rows"]
             if r["n"] > 0]
    h, w = p.img.shape[:2]
    out = []
    for text, colour, uv in todo:
        (tw, th), base = cv2.getTextSize(text, _FONT, scale, 1)
        box = free_spot((float(uv[0]), float(uv[1])), (tw, th + base), taken, (0, 0, w, h))
        if box is not None:
            taken = np.vstack([taken, box])
            out.append((text, colour, box, np.array([uv[0], uv[1]], float)))
    return out


def plot_landmarks(res: dict, path: str | Path, vector_scale: float = 5.0) -> Path:
    """Top-down map: landmarks (black crosses), mean estimates (red dots), error vectors x ``vector_scale``;
    landmark ids and per-visit errors placed so that no two labels overlap (:func:`landmark_labels`)."""
    img = np.full((820, 900, 3), 255, np.uint8)
    lms = res["landmarks"]
    lx = np.array([v[0] for v in lms.values()])
    ly = np.array([v[1] for v in lms.values()])
    rows = [r for r in res["rows"] if r["n"] > 0]
    ex = np.array([r["x"] for r in rows])
    ey = np.array([r["y"] for r in rows])
    p = Panel(img, (80, 70, 870, 760), _limits(lx, ex, pad=1.0), _limits(ly, ey, pad=1.0), "x (m)", "y (m)",
              f"landmarks (black), mean estimates (red), error vectors x{vector_scale:g} (blue)", equal=True)
    import cv2

    for v in lms.values():
        u, w = p.px(v[0], v[1])
        cv2.drawMarker(img, (int(u), int(w)), (0, 0, 0), cv2.MARKER_CROSS, 14, 2)
    for r in rows:
        a = p.px(r["truth_x"], r["truth_y"])
        b = p.px(r["truth_x"] + vector_scale * r["error_x"], r["truth_y"] + vector_scale * r["error_y"])
        cv2.arrowedLine(img, (int(a[0]), int(a[1])), (int(b[0]), int(b[1])), (200, 80, 0), 2, cv2.LINE_AA,
                        tipLength=0.2)
    p.points(ex, ey, (30, 30, 220), 4)
    for text, colour, box, anchor in landmark_labels(res, p):
        near = np.clip(anchor, box[:2], box[2:])
        if np.hypot(*(near - anchor)) > _LABEL_RINGS[1]:  # a leader line to a label placed farther out
            cv2.line(img, tuple(int(c) for c in anchor), tuple(int(c) for c in near), (170, 170, 170), 1,
                     cv2.LINE_AA)
        base = int(box[1]) + cv2.getTextSize(text, _FONT, 0.45, 1)[0][1]
        cv2.putText(img, text, (int(box[0]), base), _FONT, 0.45, colour, 1, cv2.LINE_AA)
    return _save(img, path)


def plot_trajectories(res: dict, path: str | Path) -> Path:
    """Top-down truth (grey) and estimated tracks (colours)."""
    est, gt = res["_est"], res["_gt"]
    img = np.full((820, 900, 3), 255, np.uint8)
    p = Panel(img, (80, 70, 870, 760), _limits(gt["x"], est["x"]), _limits(gt["y"], est["y"]), "x (m)", "y (m)",
              "truth (grey) and estimated tracks (colours)", equal=True)
    for g in sorted(set(gt["id"].tolist())):
        m = gt["id"] == g
        o = np.argsort(gt["frame"][m])
        p.line(gt["x"][m][o], gt["y"][m][o], (160, 160, 160), 3)
    for k, t in enumerate(sorted(set(est["track_id"].tolist()), key=str)):
        m = est["track_id"] == t
        o = np.argsort(est["frame"][m])
        p.line(est["x"][m][o], est["y"][m][o], PALETTE[k % len(PALETTE)], 1)
    return _save(img, path)


def match_time_axis(m: dict) -> tuple[np.ndarray, str]:
    """(M,) time axis of the matches and its label: times (s), or the frame index when the positions had no
    time column (all NaN)."""
    t = np.asarray(m["time"], float)
    if t.size and np.isnan(t).all():
        return np.asarray(m["frame"], float), "frame"
    return t, "time (s)"


def plot_error_over_time(res: dict, path: str | Path, fps_gap: float = 1.0) -> Path:
    """Matched error (m) over time per track (one colour per track)."""
    m = res["matches"]
    img = np.full((520, 1000, 3), 255, np.uint8)
    t, label = match_time_axis(m)
    p = Panel(img, (80, 60, 960, 450), _limits(t, pad=0.0), (0.0, max(res["gate"], 0.05)), label,
              "error (m)", "matched floor-position error per track")
    for k, tr in enumerate(sorted(set(m["track"].tolist()), key=str)):
        s = m["track"] == tr
        o = np.argsort(t[s])
        col = PALETTE[k % len(PALETTE)]
        p.line(t[s][o], m["d"][s][o], col, 1, gap=fps_gap)
    return _save(img, path)


def line_walks(res: dict, min_length: float = 2.0, max_dev: float = 0.05, max_angle_deg: float = 5.0
               ) -> list[dict]:
    """Truth trajectories that are straight walks along a world axis (the thesis' x = 5.0 m line): spread
    across the principal axis <= ``max_dev`` (m), length >= ``min_length`` (m), direction within
    ``max_angle_deg`` of the x or y axis. Returns {id, point (2,), direction (2,), normal (2,)}."""
    gt = res["_gt"]
    out = []
    for g in sorted(set(gt["id"].tolist())):
        m = gt["id"] == g
        P = np.c_[gt["x"][m], gt["y"][m]]
        if len(P) < 3:
            continue
        c = P.mean(axis=0)
        _, s, vt = np.linalg.svd(P - c, full_matrices=False)
        along = (P - c) @ vt[0]
        across = (P - c) @ vt[1]
        d = vt[0]
        ang = np.degrees(np.arctan2(min(abs(d[0]), abs(d[1])), max(abs(d[0]), abs(d[1]))))
        if along.max() - along.min() >= min_length and np.abs(across).max() <= max_dev and ang <= max_angle_deg:
            if (abs(d[1]) >= abs(d[0]) and d[1] < 0) or (abs(d[0]) > abs(d[1]) and d[0] < 0):
                d = -d
            out.append({"id": g, "point": c, "direction": d, "normal": np.array([d[1], -d[0]])})
    return out


def plot_line_walk(res: dict, walk: dict, path: str | Path) -> Path:
    """Thesis Figure 5.21 style: cross-line error (m; x error for a line of constant x) and speed (m/s) over
    time of the estimates matched to one straight truth walk."""
    m = res["matches"]
    s = m["gt"] == walk["id"]
    est = res["_est"]
    time, time_label = match_time_axis(m)
    o = np.argsort(time[s])
    t = time[s][o]
    tracks = m["track"][s][o]
    frames = m["frame"][s][o]
    # estimate positions of the matched rows
    key = {(int(f), str(tr)): i for i, (f, tr) in enumerate(zip(est["frame"], est["track_id"], strict=True))}
    idx = np.array([key[(int(f), str(tr))] for f, tr in zip(frames, tracks, strict=True)], int)
    P = np.c_[est["x"][idx], est["y"][idx]] if idx.size else np.zeros((0, 2))
    n = walk["normal"]
    vertical = abs(walk["direction"][1]) >= abs(walk["direction"][0])
    # signed cross-line error: estimate minus the line, along +x for a line of constant x (thesis: x - 5.0 m)
    sign_axis = np.array([1.0, 0.0]) if vertical else np.array([0.0, 1.0])
    nn = n if n @ sign_axis >= 0 else -n
    err = (P - walk["point"]) @ nn
    dt = np.diff(t)
    with np.errstate(invalid="ignore", divide="ignore"):
        speed = np.linalg.norm(np.diff(P, axis=0), axis=1) / np.where(dt > 0, dt, np.nan)
    img = np.full((760, 1000, 3), 255, np.uint8)
    axis_name = "x" if vertical else "y"
    line_val = walk["point"][0] if vertical else walk["point"][1]
    lim = max(0.1, float(np.nanmax(np.abs(err))) * 1.1) if err.size else 0.1
    p1 = Panel(img, (90, 60, 960, 330), _limits(t, pad=0.0), (-lim, lim), time_label, f"{axis_name} error (m)",
               f"line walk of truth {walk['id']} ({axis_name} = {line_val:.2f} m): estimate - line")
    p1.line(t, err, PALETTE[0], 1, gap=1.0)
    smax = max(0.5, float(np.nanmax(speed)) * 1.1) if speed.size and np.isfinite(speed).any() else 2.0
    p2 = Panel(img, (90, 430, 960, 700), _limits(t, pad=0.0), (0.0, smax), time_label,
               "speed (m/s)" if time_label == "time (s)" else "speed (m/frame)",
               "estimated speed (finite differences of matched estimates)")
    p2.line(t[1:], speed, PALETTE[1], 1, gap=1.0)
    return _save(img, path)
