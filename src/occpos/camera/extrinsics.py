"""Extrinsic calibration from world landmarks and their clicked pixels (``occpos calibrate extrinsics``).

Coplanar landmarks (all on the floor) admit two PnP solutions (the planar ambiguity; GUIDE section 2, OpenCV
issue 8813). Both come from ``cv2.solvePnPGeneric(..., SOLVEPNP_IPPE)``; non-coplanar sets use SQPnP (and the
iterative solver where >= 6 points). Every candidate is refined with Levenberg-Marquardt
(``cv2.solvePnPRefineLM``) and checked: finite, camera centre above the floor (Z > 0), all landmarks in front of
the camera. The valid candidate with the lowest reprojection RMS wins; all candidates are reported.

Accuracy is reported per landmark as reprojection error (px) and floor error (mm: the clicked pixel
back-projected to the landmark's plane Z = z vs the landmark), and, because a pose fitted to a landmark flatters
that landmark (thesis section 5.3, "a student who creates his own exam"), as leave-one-out floor error: pose from
all landmarks but i, then landmark i measured.
"""

from __future__ import annotations

import datetime as _dt
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from occpos.camera.landmarks import Table, read_landmarks, read_points
from occpos.camera.model import Camera
from occpos.errors import CalibrationError, InputError

MIN_POINTS = 4          # PnP with a unique solution needs >= 4 points (IPPE: 4 coplanar; SQPnP: 3, but ambiguous)
COLLINEAR_REL = 1e-3    # 2nd singular value / 1st of the centred landmarks below this: collinear (chosen here)
COLLINEAR_ABS = 0.02    # ... or below 2 cm spread across the line (m, chosen here)
COPLANAR_REL = 1e-3     # 3rd / 1st singular value below this: coplanar -> IPPE (chosen here)
_LM_CRITERIA = (3, 100, 1e-12)  # EPS | COUNT: 100 iterations (OpenCV default 20, FLT_EPSILON; chosen here)


@dataclass
class Correspondences:
    """Matched landmarks: ``ids`` (N,), ``xyz`` (N, 3) metres, ``uv`` (N, 2) pixels, ``lines`` in POINTS.csv."""

    ids: list[str]
    xyz: np.ndarray
    uv: np.ndarray
    lines: list[int]
    landmarks_path: Path
    points_path: Path


@dataclass
class Candidate:
    method: str
    rvec: np.ndarray
    tvec: np.ndarray
    rms_px: float
    valid: bool
    reason: str
    center: np.ndarray

    def as_dict(self) -> dict:
        return {"method": self.method, "rms_px": self.rms_px, "valid": self.valid, "reason": self.reason,
                "center": self.center.tolist(), "rvec": self.rvec.tolist(), "tvec": self.tvec.tolist()}


@dataclass
class PoseSolution:
    rvec: np.ndarray
    tvec: np.ndarray
    chosen: int
    candidates: list[Candidate]
    coplanar: bool
    inliers: np.ndarray            # (N,) bool


@dataclass
class ExtrinsicsResult:
    camera: Camera
    report: dict
    corr: Correspondences
    warnings: list[str] = field(default_factory=list)


# ------------------------------------------------------------------- input
def match(landmarks: Table, points: Table, camera: Camera) -> Correspondences:
    """Pair POINTS rows with LANDMARKS by id; check ids, count, pixel range and geometry (one-line errors)."""
    lm = landmarks.index()
    for pid, line in zip(points.ids, points.lines, strict=True):
        if pid not in lm:
            raise InputError(f"{points.path}:{line}: unknown landmark id '{pid}' (not in {landmarks.path}; "
                             f"known: {', '.join(landmarks.ids)})")
    ids = list(points.ids)
    if len(ids) < MIN_POINTS:
        raise InputError(f"{points.path}: {len(ids)} point(s) given; need at least {MIN_POINTS} landmarks "
                         "for the camera pose")
    xyz = landmarks.values[[lm[i] for i in ids]]
    uv = points.values.copy()
    w, h = camera.image_size
    inside = camera.in_image(uv)
    if not inside.all():
        k = int(np.flatnonzero(~inside)[0])
        raise InputError(f"{points.path}:{points.lines[k]}: pixel ({uv[k, 0]:g}, {uv[k, 1]:g}) of landmark "
                         f"'{ids[k]}' is outside the {w}x{h} image of camera {camera.name} (wrong camera file, or "
                         "points clicked at another resolution?)")
    corr = Correspondences(ids, xyz, uv, list(points.lines), landmarks.path, points.path)
    check_geometry(corr)
    return corr


def _spread(xyz: np.ndarray) -> np.ndarray:
    """(N, 3) -> (3,) singular values of the centred points (metres)."""
    return np.linalg.svd(xyz - xyz.mean(axis=0), compute_uv=False)


def check_geometry(corr: Correspondences) -> None:
    s = _spread(corr.xyz)
    if s[1] < max(COLLINEAR_REL * s[0], COLLINEAR_ABS):
        raise InputError(f"{corr.points_path}: landmarks {', '.join(corr.ids)} are (nearly) collinear "
                         f"(spread {s[1]:.3f} m across the line, from {corr.landmarks_path}); "
                         "the pose needs landmarks spread over the floor")


def is_coplanar(xyz: np.ndarray) -> bool:
    s = _spread(xyz)
    return bool(s[2] < COPLANAR_REL * s[0])


# ------------------------------------------------------------------ solving
def _rms(camera: Camera, rvec: np.ndarray, tvec: np.ndarray, xyz: np.ndarray, uv: np.ndarray) -> float:
    import cv2

    proj, _ = cv2.projectPoints(xyz.reshape(-1, 1, 3), rvec, tvec, camera.K, camera.dist)
    e = np.linalg.norm(proj.reshape(-1, 2) - uv, axis=1)
    return float(np.sqrt(np.mean(e ** 2)))


def _check(rvec: np.ndarray, tvec: np.ndarray, xyz: np.ndarray) -> tuple[bool, str, np.ndarray]:
    import cv2

    if not (np.all(np.isfinite(rvec)) and np.all(np.isfinite(tvec))):
        return False, "not finite", np.full(3, np.nan)
    R = cv2.Rodrigues(rvec)[0]
    c = -R.T @ tvec
    zc = (xyz @ R.T + tvec)[:, 2]
    if c[2] <= 0:
        return False, f"camera below the floor (z = {c[2]:.2f} m)", c
    if np.any(zc <= 0):
        return False, f"{int(np.sum(zc <= 0))} landmark(s) behind the camera", c
    return True, "", c


def _candidates(camera: Camera, xyz: np.ndarray, uv: np.ndarray, coplanar: bool) -> list[Candidate]:
    """All raw PnP solutions (before refinement), each checked for physical validity."""
    import cv2

    obj = xyz.reshape(-1, 1, 3).astype(np.float64)
    img = uv.reshape(-1, 1, 2).astype(np.float64)
    methods = [("IPPE", cv2.SOLVEPNP_IPPE)] if coplanar else [("SQPNP", cv2.SOLVEPNP_SQPNP)]
    if not coplanar and len(xyz) >= 6:
        methods.append(("ITERATIVE", cv2.SOLVEPNP_ITERATIVE))
    out: list[Candidate] = []
    for name, flag in methods:
        try:
            n, rvecs, tvecs, _errs = cv2.solvePnPGeneric(obj, img, camera.K, camera.dist, flags=flag)
        except cv2.error:
            continue
        for k in range(int(n)):
            rvec, tvec = rvecs[k].reshape(3).astype(float), tvecs[k].reshape(3).astype(float)
            valid, reason, c = _check(rvec, tvec, xyz)
            rms = _rms(camera, rvec, tvec, xyz, uv) if np.all(np.isfinite(rvec)) else float("nan")
            out.append(Candidate(f"{name}#{k}", rvec, tvec, rms, valid, reason, c))
    return out


def _refine(camera: Camera, xyz: np.ndarray, uv: np.ndarray, rvec: np.ndarray,
            tvec: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Levenberg-Marquardt on the pixel reprojection error (with distortion)."""
    import cv2

    try:  # (3, 1) arrays: with (3,) inputs OpenCV 5.1 silently returns them unrefined (measured)
        r2, t2 = cv2.solvePnPRefineLM(xyz.reshape(-1, 1, 3), uv.reshape(-1, 1, 2), camera.K, camera.dist,
                                      rvec.reshape(3, 1).copy(), tvec.reshape(3, 1).copy(), criteria=_LM_CRITERIA)
    except cv2.error:
        return rvec, tvec
    return r2.reshape(3).astype(float), t2.reshape(3).astype(float)


def solve_pose(camera: Camera, xyz: np.ndarray, uv: np.ndarray, *, ransac: bool = False,
               ransac_px: float = 8.0, where: str = "points") -> PoseSolution:
    """(N, 3) world metres + (N, 2) pixels -> the physically valid world->camera pose, LM-refined.

    The raw candidate (IPPE pair, or SQPnP/iterative) with the lowest reprojection RMS among the valid ones is
    refined; the refined pose is kept if it is still valid and not worse. Raises :class:`CalibrationError`
    (naming ``where``) when no candidate is valid.
    """
    import cv2

    inliers = np.ones(len(xyz), bool)
    if ransac and len(xyz) > MIN_POINTS:
        ok, _r, _t, idx = cv2.solvePnPRansac(xyz.reshape(-1, 1, 3), uv.reshape(-1, 1, 2), camera.K, camera.dist,
                                             iterationsCount=500, reprojectionError=float(ransac_px),
                                             confidence=0.999, flags=cv2.SOLVEPNP_EPNP)
        if ok and idx is not None and len(idx) >= MIN_POINTS:
            inliers = np.zeros(len(xyz), bool)
            inliers[idx.ravel()] = True
    X, U = xyz[inliers], uv[inliers]
    coplanar = is_coplanar(X)
    cands = _candidates(camera, X, U, coplanar)
    valid = [k for k, c in enumerate(cands) if c.valid and np.isfinite(c.rms_px)]
    if not valid:
        detail = "; ".join(f"{c.method}: {c.reason or 'invalid'}" for c in cands) or "PnP returned no solution"
        raise CalibrationError(f"{where}: no valid camera pose ({detail}); check that the pixels belong to the "
                               "listed landmarks and that landmark x/y are not swapped or mirrored")
    best = min(valid, key=lambda k: cands[k].rms_px)
    c = cands[best]
    rvec, tvec = _refine(camera, X, U, c.rvec, c.tvec)
    ok, _reason, _c = _check(rvec, tvec, X)
    if not ok or not _rms(camera, rvec, tvec, X, U) <= c.rms_px + 1e-9:
        rvec, tvec = c.rvec, c.tvec
    return PoseSolution(rvec, tvec, best, cands, coplanar, inliers)


# --------------------------------------------------------------- evaluation
def landmark_errors(camera: Camera, xyz: np.ndarray, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Posed camera, (N, 3) landmarks, (N, 2) clicked pixels -> (reprojection px (N,), floor dxy m (N, 2),
    floor error m (N,)). Floor error: pixel back-projected to the plane Z = z of its landmark, minus the landmark.
    """
    rep = np.linalg.norm(camera.project(xyz) - uv, axis=1)
    bp = camera.backproject(uv, xyz[:, 2])
    dxy = bp[:, :2] - xyz[:, :2]
    return rep, dxy, np.linalg.norm(dxy, axis=1)


def leave_one_out(camera: Camera, xyz: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """(N,) floor error (m) of landmark i measured with the pose fitted to all others; NaN where impossible."""
    n = len(xyz)
    out = np.full(n, np.nan)
    if n - 1 < MIN_POINTS:
        return out
    for i in range(n):  # N small (landmarks): one PnP per landmark
        keep = np.arange(n) != i
        s = _spread(xyz[keep])
        if s[1] < max(COLLINEAR_REL * s[0], COLLINEAR_ABS):
            continue
        try:
            sol = solve_pose(camera, xyz[keep], uv[keep])
        except CalibrationError:
            continue
        cam_i = camera.with_pose(sol.rvec, sol.tvec)
        bp = cam_i.backproject(uv[i:i + 1], xyz[i, 2])
        out[i] = float(np.linalg.norm(bp[0, :2] - xyz[i, :2]))
    return out


def _rms_of(a: np.ndarray) -> float | None:
    a = a[np.isfinite(a)]
    return float(np.sqrt(np.mean(a ** 2))) if a.size else None


def calibrate_extrinsics(camera: Camera, landmarks_path: str | Path, points_path: str | Path, *,
                         ransac: bool = False, ransac_px: float = 8.0) -> ExtrinsicsResult:
    """Read the CSVs, solve the pose, evaluate it; returns the posed camera and the report."""
    landmarks = read_landmarks(landmarks_path)
    points = read_points(points_path)
    corr = match(landmarks, points, camera)
    sol = solve_pose(camera, corr.xyz, corr.uv, ransac=ransac, ransac_px=ransac_px, where=str(corr.points_path))
    inl = sol.inliers
    cam = camera.with_pose(sol.rvec, sol.tvec)
    rep, dxy, fl = landmark_errors(cam, corr.xyz, corr.uv)
    loo = np.full(len(corr.ids), np.nan)
    loo[inl] = leave_one_out(camera, corr.xyz[inl], corr.uv[inl])
    center = cam.center
    warnings: list[str] = []
    others = [c for k, c in enumerate(sol.candidates) if k != sol.chosen]
    chosen = sol.candidates[sol.chosen]
    for c in others:
        same = np.linalg.norm(c.center - chosen.center) < 0.01  # 1 cm: the same pose found twice
        if c.valid and not same and np.isfinite(c.rms_px) and c.rms_px < 1.5 * chosen.rms_px + 0.5:
            warnings.append(f"ambiguous pose: candidate {c.method} also valid with RMS {c.rms_px:.2f} px "
                            f"(chosen {chosen.rms_px:.2f} px); add landmarks nearer the camera or off the floor")
    if (~inl).any():
        warnings.append("RANSAC outliers (not used for the pose): "
                        + ", ".join(f"{i} ({e:.1f} px)" for i, e, o in zip(corr.ids, rep, inl, strict=True) if not o))
    if np.all(np.isnan(loo)):
        warnings.append(f"leave-one-out needs >= {MIN_POINTS + 1} usable landmarks")
    date = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
    rows = []
    for k, lid in enumerate(corr.ids):
        u_p, v_p = cam.project(corr.xyz[k:k + 1])[0]
        rows.append({"id": lid, "x": corr.xyz[k, 0], "y": corr.xyz[k, 1], "z": corr.xyz[k, 2],
                     "u": corr.uv[k, 0], "v": corr.uv[k, 1], "u_proj": u_p, "v_proj": v_p,
                     "reproj_px": rep[k], "floor_mm": fl[k] * 1000, "floor_dx_mm": dxy[k, 0] * 1000,
                     "floor_dy_mm": dxy[k, 1] * 1000,
                     "loo_floor_mm": loo[k] * 1000 if np.isfinite(loo[k]) else None, "inlier": bool(inl[k])})
    summary = {
        "rms_reproj_px": _rms_of(rep[inl]),
        "rms_floor_mm": _rms_of(fl[inl] * 1000),
        "loo_rms_floor_mm": _rms_of(loo * 1000),
        "max_floor_mm": float(np.max(fl[inl]) * 1000),
    }
    report = {
        "kind": "occpos-extrinsics-report/1",
        "camera": camera.name,
        "image_size": list(camera.image_size),
        "landmarks": str(corr.landmarks_path),
        "points": str(corr.points_path),
        "n_points": len(corr.ids),
        "n_inliers": int(inl.sum()),
        "coplanar": sol.coplanar,
        "ransac": ransac,
        "candidates": [c.as_dict() for c in sol.candidates],
        "chosen": sol.chosen,
        "rvec": sol.rvec.tolist(), "tvec": sol.tvec.tolist(),
        "center": center.tolist(), "height_m": float(center[2]),
        **summary,
        "per_landmark": rows,
        "warnings": warnings,
        "date": date,
    }
    meta = {
        "rms_px": round(summary["rms_reproj_px"], 4),
        "rms_floor_mm": round(summary["rms_floor_mm"], 2),
        "loo_rms_floor_mm": None if summary["loo_rms_floor_mm"] is None else round(summary["loo_rms_floor_mm"], 2),
        "method": chosen.method + "+LM",
        "per_landmark": {r["id"]: {"reproj_px": round(float(r["reproj_px"]), 3),
                                   "floor_mm": round(float(r["floor_mm"]), 1)} for r in rows},
        "source": {"landmarks": str(corr.landmarks_path), "points": str(corr.points_path)},
        "date": date,
    }
    cam = cam.with_pose(sol.rvec, sol.tvec, extrinsics=meta)
    return ExtrinsicsResult(cam, report, corr, warnings)


def format_table(report: dict) -> str:
    """Terminal table of the per-landmark errors and the summary."""
    lines = [f"{'id':>8} {'x m':>8} {'y m':>8} {'z m':>6} {'u px':>9} {'v px':>9} {'reproj px':>9} "
             f"{'floor mm':>9} {'LOO mm':>9}"]
    for r in report["per_landmark"]:
        loo = "-" if r["loo_floor_mm"] is None else f"{r['loo_floor_mm']:.1f}"
        mark = "" if r["inlier"] else "  outlier"
        lines.append(f"{r['id']:>8} {r['x']:8.3f} {r['y']:8.3f} {r['z']:6.3f} {r['u']:9.2f} {r['v']:9.2f} "
                     f"{r['reproj_px']:9.2f} {r['floor_mm']:9.1f} {loo:>9}{mark}")
    c = report["center"]
    loo = report["loo_rms_floor_mm"]
    lines.append(f"RMS reprojection {report['rms_reproj_px']:.2f} px, RMS floor {report['rms_floor_mm']:.1f} mm, "
                 f"leave-one-out RMS floor {'-' if loo is None else f'{loo:.1f}'} mm")
    lines.append(f"camera at ({c[0]:.3f}, {c[1]:.3f}, {c[2]:.3f}) m, height {report['height_m']:.3f} m")
    for k, cand in enumerate(report["candidates"]):
        tag = "chosen" if k == report["chosen"] else ("valid" if cand["valid"] else f"rejected: {cand['reason']}")
        lines.append(f"  candidate {cand['method']} (before LM): RMS {cand['rms_px']:.2f} px, camera z "
                     f"{cand['center'][2]:.2f} m ({tag})")
    return "\n".join(lines)


# ------------------------------------------------------------------ debug
def _polyline(camera: Camera, pts: np.ndarray) -> list[np.ndarray]:
    """(M, 3) world polyline -> pixel pieces (split where points are behind the camera / far off-image)."""
    uv = camera.project(pts)
    w, h = camera.image_size
    ok = np.isfinite(uv).all(axis=1) & camera.in_image(np.nan_to_num(uv, nan=-1e9), margin=max(w, h))
    pieces, cur = [], []
    for good, p in zip(ok, uv, strict=True):
        if good:
            cur.append(p)
        elif cur:
            pieces.append(np.array(cur))
            cur = []
    if cur:
        pieces.append(np.array(cur))
    return [p for p in pieces if len(p) >= 2]


def draw_debug(camera: Camera, image: np.ndarray, report: dict, corr: Correspondences) -> np.ndarray:
    """Draw a 1 m floor grid, world axes (x red, y green, z blue; 1 m), clicked landmarks (green circles, ids)
    and their reprojections (red crosses) on a copy of ``image`` (H, W, 3) BGR."""
    import cv2

    img = image.copy()
    lo = np.floor(corr.xyz[:, :2].min(axis=0)) - 1
    hi = np.ceil(corr.xyz[:, :2].max(axis=0)) + 1
    lo, hi = np.minimum(lo, 0), np.maximum(hi, 0)
    s = np.linspace(0, 1, 101)
    for x in np.arange(lo[0], hi[0] + 0.5):
        line = np.c_[np.full_like(s, x), lo[1] + s * (hi[1] - lo[1]), np.zeros_like(s)]
        for p in _polyline(camera, line):
            cv2.polylines(img, [np.round(p).astype(np.int32)], False, (255, 255, 0), 1, cv2.LINE_AA)
    for y in np.arange(lo[1], hi[1] + 0.5):
        line = np.c_[lo[0] + s * (hi[0] - lo[0]), np.full_like(s, y), np.zeros_like(s)]
        for p in _polyline(camera, line):
            cv2.polylines(img, [np.round(p).astype(np.int32)], False, (255, 255, 0), 1, cv2.LINE_AA)
    for axis, color in ((0, (0, 0, 255)), (1, (0, 200, 0)), (2, (255, 0, 0))):
        seg = np.zeros((21, 3))
        seg[:, axis] = np.linspace(0, 1, 21)
        for p in _polyline(camera, seg):
            cv2.polylines(img, [np.round(p).astype(np.int32)], False, color, 3, cv2.LINE_AA)
    for r in report["per_landmark"]:
        c = (int(round(r["u"])), int(round(r["v"])))
        cv2.circle(img, c, 8, (0, 255, 0), 2, cv2.LINE_AA)
        if r["u_proj"] is not None and np.isfinite(r["u_proj"]):
            q = (int(round(r["u_proj"])), int(round(r["v_proj"])))
            cv2.drawMarker(img, q, (0, 0, 255), cv2.MARKER_CROSS, 14, 2, cv2.LINE_AA)
        label = f"{r['id']} {r['floor_mm']:.0f}mm"
        cv2.putText(img, label, (c[0] + 10, c[1] - 10), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 3, cv2.LINE_AA)
        cv2.putText(img, label, (c[0] + 10, c[1] - 10), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 1,
                    cv2.LINE_AA)
    return img
