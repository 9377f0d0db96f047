#!/usr/bin/env python
"""Convert the PETS 2009 Tsai calibration of View_001 to an occpos (OpenCV-model) camera file, and verify it.

Usage::

    python scripts/convert_pets_calibration.py [--data ../shared/data/pets2009-s2l1] \
        [-o calib/pets2009_view001.yaml]

Method (docs/pets_calibration.md has the derivation):

1. Tsai's model (R. Tsai 1987; the reference C code ``cal_tran.c`` that OpenTraj's
   ``camera_calibration_tsai.py`` transcribes): world (mm) -> camera ``Xc = R Xw + T`` with
   ``R = Rz(rz) Ry(ry) Rx(rx)``; undistorted sensor coordinates ``Xu = f xc / zc`` (mm); distortion
   ``Xu = Xd (1 + kappa1 rd^2)`` (distorted -> undistorted, mm); pixels ``u = Xd sx / dpx + Cx``,
   ``v = Yd / dpy + Cy``.
2. OpenCV pinhole: ``fx = f sx / dpx``, ``fy = f / dpy``, ``cx = Cx``, ``cy = Cy``; rvec = Rodrigues(R),
   tvec = T / 1000 m.
3. Distortion: in normalised coordinates Tsai's inverse model is ``x_u = x_d (1 + kappa1 f^2 r_d^2)``;
   OpenCV's forward model ``x_d = x_u (1 + k1 r_u^2 + k2 r_u^4 + k3 r_u^6)`` is fitted to it by linear least
   squares on the pixel error over a grid of image points (the whole image plus a margin).
4. Verification: every annotated box bottom centre (``annotations/PETS2009-S2L1.xml``) is back-projected onto
   Z = 0 with the OpenCV camera and compared with ``DERIVED_footpoint_world_View001.csv`` (computed with the
   exact Tsai model); the derived world points are also projected with the OpenCV camera and
   compared in pixels.
"""

from __future__ import annotations

import argparse
import csv
import sys
import xml.etree.ElementTree as ET
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
DEFAULT_DATA = REPO.parent / "shared" / "data" / "pets2009-s2l1"
GRID_MARGIN = 0.15  # fraction of the image size added around the image for the distortion fit (box bottoms
# of people leaving the view lie up to ~40 px outside the 768x576 frame, measured on PETS2009-S2L1.xml)


def read_tsai(path: Path) -> dict[str, float]:
    """All numeric attributes of the Tsai camera XML (Geometry, Intrinsic, Extrinsic) as one flat dict."""
    root = ET.parse(path).getroot()
    out: dict[str, float] = {}
    for tag in ("Geometry", "Intrinsic", "Extrinsic"):
        el = root.find(tag)
        if el is None:
            raise SystemExit(f"{path}: missing <{tag}>")
        out.update({k: float(v) for k, v in el.attrib.items()})
    return out


def tsai_rotation(rx: float, ry: float, rz: float) -> np.ndarray:
    """(3, 3) world -> camera rotation of Tsai's cal_tran.c (``calc_rr``): R = Rz(rz) Ry(ry) Rx(rx)."""
    sa, ca = np.sin(rx), np.cos(rx)
    sb, cb = np.sin(ry), np.cos(ry)
    sg, cg = np.sin(rz), np.cos(rz)
    return np.array([[cb * cg, cg * sa * sb - ca * sg, sa * sg + ca * cg * sb],
                     [cb * sg, sa * sb * sg + ca * cg, ca * sb * sg - cg * sa],
                     [-sb, cb * sa, ca * cb]])


def tsai_image_to_world(t: dict[str, float], uv: np.ndarray, zw: float = 0.0) -> np.ndarray:
    """(N, 2) pixels -> (N, 2) world mm on Z = zw with the exact Tsai model (ray / plane intersection)."""
    R = tsai_rotation(t["rx"], t["ry"], t["rz"])
    T = np.array([t["tx"], t["ty"], t["tz"]])
    xd = t["dpx"] * (uv[:, 0] - t["cx"]) / t["sx"]
    yd = t["dpy"] * (uv[:, 1] - t["cy"])
    k = 1.0 + t["kappa1"] * (xd ** 2 + yd ** 2)
    d_cam = np.stack([xd * k, yd * k, np.full(len(uv), t["focal"])], axis=1)
    d = d_cam @ R  # R^T d
    c = -R.T @ T
    s = (zw - c[2]) / d[:, 2]
    return c[:2] + s[:, None] * d[:, :2]


def tsai_world_to_image(t: dict[str, float], xyz: np.ndarray) -> np.ndarray:
    """(N, 3) world mm -> (N, 2) pixels with the exact Tsai model (Newton on Ru = Rd (1 + kappa1 Rd^2))."""
    R = tsai_rotation(t["rx"], t["ry"], t["rz"])
    xc = xyz @ R.T + np.array([t["tx"], t["ty"], t["tz"]])
    Xu = t["focal"] * xc[:, 0] / xc[:, 2]
    Yu = t["focal"] * xc[:, 1] / xc[:, 2]
    ru = np.hypot(Xu, Yu)
    rd = ru.copy()
    for _ in range(30):  # monotonic for kappa1 > 0: Newton converges from rd = ru
        rd -= (rd * (1 + t["kappa1"] * rd ** 2) - ru) / (1 + 3 * t["kappa1"] * rd ** 2)
    lam = np.divide(rd, ru, out=np.ones_like(ru), where=ru > 0)
    return np.stack([Xu * lam * t["sx"] / t["dpx"] + t["cx"], Yu * lam / t["dpy"] + t["cy"]], axis=1)


def fit_distortion(t: dict[str, float], K: np.ndarray, size: tuple[int, int], n_coef: int = 3
                   ) -> tuple[np.ndarray, dict[str, float]]:
    """OpenCV (k1, k2, p1=0, p2=0, k3) fitted to Tsai's kappa1 over a pixel grid -> (dist (5,), stats)."""
    w, h = size
    mx, my = GRID_MARGIN * w, GRID_MARGIN * h
    u, v = np.meshgrid(np.linspace(-mx, w - 1 + mx, 97), np.linspace(-my, h - 1 + my, 73))
    uv = np.stack([u.ravel(), v.ravel()], axis=1)
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    xd = np.stack([(uv[:, 0] - cx) / fx, (uv[:, 1] - cy) / fy], axis=1)
    kf2 = t["kappa1"] * t["focal"] ** 2  # kappa1 in normalised units: r_d(mm)^2 = f^2 r_d(norm)^2
    # Tsai sensor coords: Xd(mm) = dpx (u - Cx) / sx = f (u - Cx) / fx, Yd(mm) = f (v - Cy) / fy -> consistent
    xu = xd * (1.0 + kf2 * np.sum(xd ** 2, axis=1, keepdims=True))
    r2 = np.sum(xu ** 2, axis=1)
    # pixel residual, linear in k: fx * (xu * sum_j k_j r2^j - (xd - xu)) -> stack x and y rows
    A = np.concatenate([fx * xu[:, :1] * np.stack([r2 ** j for j in range(1, n_coef + 1)], axis=1),
                        fy * xu[:, 1:] * np.stack([r2 ** j for j in range(1, n_coef + 1)], axis=1)])
    b = np.concatenate([fx * (xd[:, 0] - xu[:, 0]), fy * (xd[:, 1] - xu[:, 1])])
    coef, *_ = np.linalg.lstsq(A, b, rcond=None)
    dist = np.zeros(5)
    dist[[0, 1, 4][:n_coef]] = coef
    res = np.hypot(*(A @ coef - b).reshape(2, -1))
    inside = (uv[:, 0] >= 0) & (uv[:, 0] <= w - 1) & (uv[:, 1] >= 0) & (uv[:, 1] <= h - 1)
    return dist, {"grid_max_px": float(res.max()), "grid_rms_px": float(np.sqrt(np.mean(res ** 2))),
                  "image_max_px": float(res[inside].max())}


def read_box_bottoms(path: Path) -> dict[tuple[int, int], tuple[float, float, float]]:
    """(frame, id) -> (u, v, box height) of every annotated box's bottom centre (pixels)."""
    out = {}
    for fr in ET.parse(path).getroot().iter("frame"):
        f = int(fr.get("number"))
        for ob in fr.iter("object"):
            b = ob.find("box")
            h = float(b.get("h"))
            out[(f, int(ob.get("id")))] = (float(b.get("xc")), float(b.get("yc")) + h / 2, h)
    return out


def read_derived(path: Path) -> dict[tuple[int, int], tuple[float, float]]:
    with path.open() as fh:
        return {(int(r["frame"]), int(r["id"])): (float(r["X_mm"]), float(r["Y_mm"]))
                for r in csv.DictReader(fh)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA, help="pets2009-s2l1 folder of ../shared/data")
    ap.add_argument("-o", "--output", type=Path, default=REPO / "calib" / "pets2009_view001.yaml")
    ap.add_argument("--coefficients", type=int, default=3, choices=(1, 2, 3), help="radial terms fitted")
    args = ap.parse_args(argv)

    sys.path.insert(0, str(REPO / "src"))
    import cv2

    from occpos.camera.io import save_camera
    from occpos.camera.model import Camera

    t = read_tsai(args.data / "calibration" / "View_001.xml")
    size = (int(t["width"]), int(t["height"]))
    K = np.array([[t["focal"] * t["sx"] / t["dpx"], 0.0, t["cx"]],
                  [0.0, t["focal"] / t["dpy"], t["cy"]],
                  [0.0, 0.0, 1.0]])
    dist, fit = fit_distortion(t, K, size, args.coefficients)
    R = tsai_rotation(t["rx"], t["ry"], t["rz"])
    rvec = cv2.Rodrigues(R)[0].ravel()
    tvec = np.array([t["tx"], t["ty"], t["tz"]]) / 1000.0  # mm -> m
    cam = Camera(name="pets2009_view001", image_size=size, K=K, dist=dist, rvec=rvec, tvec=tvec)

    # ---- verification against the derived foot points (exact Tsai back-projection of the box bottoms)
    boxes = read_box_bottoms(args.data / "annotations" / "PETS2009-S2L1.xml")
    derived = read_derived(args.data / "DERIVED_footpoint_world_View001.csv")
    keys = sorted(set(boxes) & set(derived))
    uv = np.array([boxes[k][:2] for k in keys])
    ref = np.array([derived[k] for k in keys])  # mm
    tsai_xy = tsai_image_to_world(t, uv)
    ours = cam.backproject(uv, 0.0)[:, :2] * 1000.0
    err_tsai = np.linalg.norm(tsai_xy - ref, axis=1)  # our Tsai transcription vs the derived file (rounding)
    err_mm = np.linalg.norm(ours - ref, axis=1)
    px = cam.project(np.c_[ref / 1000.0, np.zeros(len(ref))])
    err_px = np.linalg.norm(px - uv, axis=1)
    tsai_px = np.linalg.norm(tsai_world_to_image(t, np.c_[ref, np.zeros(len(ref))]) - uv, axis=1)
    inside = cam.in_image(uv)
    c = cam.center
    report = {
        "source": "PETS 2009 S2.L1 View_001.xml (Tsai model; OpenTraj commit 97ec1d5e), converted by "
                  "scripts/convert_pets_calibration.py",
        "method": f"K = [f sx/dpx, f/dpy, Cx, Cy]; R = Rz Ry Rx (Tsai cal_tran.c); tvec = T/1000; "
                  f"OpenCV radial k1..k{args.coefficients} least-squares fit to kappa1 over a {97}x{73} grid "
                  f"(image + {GRID_MARGIN:.0%} margin)",
        "tsai": {k: t[k] for k in ("focal", "kappa1", "cx", "cy", "sx", "dpx", "dpy", "tx", "ty", "tz",
                                   "rx", "ry", "rz")},
        "distortion_fit_max_px": round(fit["image_max_px"], 5),
        "distortion_fit_grid_max_px": round(fit["grid_max_px"], 5),
        "footpoints_n": len(keys),
        "footpoints_n_inside_image": int(inside.sum()),
        "footpoints_max_mm": round(float(err_mm.max()), 3),
        "footpoints_mean_mm": round(float(err_mm.mean()), 3),
        "footpoints_inside_max_mm": round(float(err_mm[inside].max()), 3),
        "footpoints_max_px": round(float(err_px.max()), 5),
        "footpoints_mean_px": round(float(err_px.mean()), 5),
        "tsai_transcription_max_mm": round(float(err_tsai.max()), 3),
        "tsai_transcription_max_px": round(float(tsai_px.max()), 5),
        "camera_height_m": round(float(c[2]), 4),
        "date": datetime.now(timezone.utc).strftime("%Y-%m-%d"),
    }
    cam.calibration = {"extrinsics": report}
    save_camera(cam, args.output)
    print(cam.describe())
    for k, v in report.items():
        if k not in ("tsai", "method", "source"):
            print(f"  {k}: {v}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
