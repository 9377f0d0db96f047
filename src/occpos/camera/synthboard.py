"""Synthetic chessboard videos with a known camera: for tests, benchmarks and checking a calibration set-up.

The renderer inverts the lens exactly: every output pixel is undistorted once (``cv2.undistortPoints``), mapped
through the board-plane homography ``[r1 r2 t]^-1`` into the board texture and sampled, so the corners seen in
the video are where ``K``, ``dist`` and the pose put them (up to interpolation, blur and noise).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np


def board_texture(board: tuple[int, int], px_per_square: int = 40) -> tuple[np.ndarray, int]:
    """(H, W) uint8 chessboard of (cols+1) x (rows+1) squares plus a one-square white margin; px per square."""
    nx, ny = board[0] + 1, board[1] + 1
    sq = px_per_square
    tex = np.full(((ny + 2) * sq, (nx + 2) * sq), 255, np.uint8)
    for j in range(ny):
        for i in range(nx):
            if (i + j) % 2 == 0:
                tex[(j + 1) * sq:(j + 2) * sq, (i + 1) * sq:(i + 2) * sq] = 0
    return tex, sq


def random_poses(n: int, rng: np.random.Generator, K: np.ndarray, dist: np.ndarray, size: tuple[int, int],
                 board: tuple[int, int], square: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """Random board poses (rvec (3,), tvec (3,) m) whose 4 outer board corners all project inside the image.

    Tilts up to 35 deg about x and y and 17.5 deg about z, 0.45-0.9 m away, board centre anywhere in the
    central 80 % of the image (ranges chosen here for a 640x480, ~600 px focal camera and a 0.3 m board).
    """
    w, h = size
    bw, bh = (board[0] + 1) * square, (board[1] + 1) * square
    outer = np.array([[-square, -square, 0], [bw, -square, 0], [bw, bh, 0], [-square, bh, 0]], float)
    poses = []
    while len(poses) < n:
        ang = np.radians(rng.uniform(-35, 35, 3) * np.array([1, 1, 0.5]))
        R = cv2.Rodrigues(ang)[0]
        distance = rng.uniform(0.45, 0.9)
        centre = np.array([bw / 2, bh / 2, 0])
        # put the board centre on a random ray through the image (biased to cover the edges)
        px = rng.uniform(0.1, 0.9) * w, rng.uniform(0.1, 0.9) * h
        ray = np.linalg.solve(K, [px[0], px[1], 1.0])
        t = ray / np.linalg.norm(ray) * distance - R @ centre
        rvec = cv2.Rodrigues(R)[0].ravel()
        uv, _ = cv2.projectPoints(outer, rvec, t, K, dist)
        uv = uv.reshape(-1, 2)
        if np.all((uv > 5) & (uv < np.array([w - 5, h - 5]))) and np.all((outer @ R.T + t)[:, 2] > 0.1):
            poses.append((rvec, t))
    return poses


def render_board_video(path: str | Path, K: np.ndarray, dist: np.ndarray, size: tuple[int, int] = (640, 480),
                       board: tuple[int, int] = (9, 6), square: float = 0.03, n_views: int = 24, seed: int = 0,
                       blur_sigma: float = 0.7, noise: float = 2.0, n_dup: int = 4,
                       n_smear: int = 3) -> tuple[list, set]:
    """Write an MJPG .avi of a chessboard (``board`` inner corners, ``square`` m) seen by camera K, dist.

    Returns (poses (one per distinct view), frame indices of the motion-smeared frames).

    Each distinct pose is followed by ``n_dup`` frames with the same pose (a held-still board: near-duplicates),
    and ``n_smear`` views are motion-blurred along x (blurred boards). Pixel noise sigma ``noise`` grey levels.
    """
    K, dist = np.asarray(K, float), np.asarray(dist, float)
    rng = np.random.default_rng(seed)
    w, h = size
    tex, sq = board_texture(board)
    # normalised undistorted coordinates of every output pixel (fixed lens: computed once)
    uu, vv = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    und = cv2.undistortPoints(np.stack([uu.ravel(), vv.ravel()], 1).reshape(-1, 1, 2), K, dist,
                              criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 40, 1e-10))
    xn = np.c_[und.reshape(-1, 2), np.ones(w * h)]  # (HW, 3)
    poses = random_poses(n_views, rng, K, dist, size, board, square)
    smear = set(rng.choice(n_views, n_smear, replace=False).tolist()) if n_smear else set()
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (w, h))
    if not writer.isOpened():
        raise OSError(f"{path}: cv2.VideoWriter (MJPG) cannot write here")
    # board-plane metres -> texture pixels: corner (0,0) is at texture (2 sq, 2 sq) minus half a pixel
    for k, (rvec, t) in enumerate(poses):
        R = cv2.Rodrigues(rvec)[0]
        H = np.c_[R[:, 0], R[:, 1], t]                # board (X, Y, 1) -> normalised camera ray
        bp = xn @ np.linalg.inv(H).T                   # (HW, 3) board plane homogeneous
        X, Y = bp[:, 0] / bp[:, 2], bp[:, 1] / bp[:, 2]
        mx = (X / square * sq + 2 * sq - 0.5).reshape(h, w).astype(np.float32)
        my = (Y / square * sq + 2 * sq - 0.5).reshape(h, w).astype(np.float32)
        img = cv2.remap(tex, mx, my, cv2.INTER_LINEAR,
                        borderMode=cv2.BORDER_CONSTANT, borderValue=170).astype(np.float64)
        img = cv2.GaussianBlur(img, (0, 0), blur_sigma)
        if k in smear:
            kern = np.ones((1, 21)) / 21.0
            img = cv2.filter2D(img, -1, kern)
        for _ in range(1 + n_dup):
            frame = np.clip(img + rng.normal(0, noise, img.shape), 0, 255).astype(np.uint8)
            writer.write(cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR))
    writer.release()
    smeared = {k * (1 + n_dup) + j for k in smear for j in range(1 + n_dup)}
    return poses, smeared
