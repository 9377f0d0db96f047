"""Board spec parsing, object points, corner detection accuracy and blur measure on rendered boards."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from occpos.camera.board import Board, board_edge_width, detect_corners, laplacian_sharpness, parse_board, to_gray
from occpos.errors import InputError


def test_parse_board():
    b = parse_board("9x6", 0.025)
    assert b == Board(9, 6, 0.025) and b.pattern_size == (9, 6) and b.n_corners == 54
    assert parse_board(" 7 X 5 ", 0.03).pattern_size == (7, 5)
    for bad in ("9by6", "9x", ""):
        with pytest.raises(InputError, match="INNER corners"):
            parse_board(bad, 0.025)
    with pytest.raises(InputError, match="at least 3x2 inner corners"):
        parse_board("1x6", 0.025)
    with pytest.raises(InputError, match="metres"):
        parse_board("9x6", 25.0)
    with pytest.raises(InputError, match="positive"):
        parse_board("9x6", -1.0)


def test_object_points_row_major():
    p = Board(4, 3, 0.05).object_points()
    assert p.shape == (12, 3) and p.dtype == np.float32
    assert np.allclose(p[1], [0.05, 0, 0]) and np.allclose(p[4], [0, 0.05, 0]) and np.all(p[:, 2] == 0)


def _render(board: Board, H: np.ndarray, size=(800, 600), sq=60, blur=0.8, noise=2.0, seed=0):
    """Board texture warped by homography H (texture px -> image px); returns (gray image, true corners (N, 2))."""
    nx, ny = board.cols + 1, board.rows + 1
    tex = np.full(((ny + 2) * sq, (nx + 2) * sq), 255, np.uint8)
    for j in range(ny):
        for i in range(nx):
            if (i + j) % 2 == 0:
                tex[(j + 1) * sq:(j + 2) * sq, (i + 1) * sq:(i + 2) * sq] = 0
    # texture continuous coords of inner corners: (2 + i) * sq; pixel-centre convention: minus 0.5
    gx, gy = np.meshgrid(np.arange(board.cols), np.arange(board.rows))
    tc = np.stack([(2 + gx.ravel()) * sq - 0.5, (2 + gy.ravel()) * sq - 0.5], 1).astype(np.float64)
    img = cv2.warpPerspective(tex, H, size, flags=cv2.INTER_LINEAR, borderValue=180).astype(np.float64)
    img = cv2.GaussianBlur(img, (0, 0), blur)
    img = np.clip(img + np.random.default_rng(seed).normal(0, noise, img.shape), 0, 255).astype(np.uint8)
    true = cv2.perspectiveTransform(tc.reshape(-1, 1, 2), H).reshape(-1, 2)
    return img, true


H_TILT = np.array([[0.9, 0.12, 60.0], [-0.05, 0.85, 50.0], [0.00012, 0.0001, 1.0]])


@pytest.mark.parametrize("detector", ["classic", "sb", "auto"])
def test_detect_corners_subpixel(detector):
    b = Board(9, 6, 0.03)
    img, true = _render(b, H_TILT)
    c = detect_corners(img, b, detector=detector)
    assert c is not None and c.shape == (54, 2)
    # either ordering (a 9x6 board is symmetric under a half turn)
    err = min(np.linalg.norm(c - true, axis=1).mean(), np.linalg.norm(c[::-1] - true, axis=1).mean())
    # px, mean over corners (measured: classic 0.025, SB 0.08 on this render)
    assert err < (0.15 if detector == "sb" else 0.05), err


def test_no_board_and_wrong_size():
    b = Board(9, 6, 0.03)
    img, _ = _render(b, H_TILT)
    assert detect_corners(np.full((480, 640), 128, np.uint8), b) is None
    assert detect_corners(img, Board(8, 6, 0.03), detector="classic") is None
    with pytest.raises(InputError, match="--detector"):
        detect_corners(img, b, detector="magic")


def test_blur_measures_rank_blurred_boards():
    b = Board(9, 6, 0.03)
    sharp, _ = _render(b, H_TILT, blur=0.7)
    soft, _ = _render(b, H_TILT, blur=2.5)
    cs, cb = detect_corners(sharp, b), detect_corners(soft, b)
    assert cs is not None and cb is not None
    assert board_edge_width(soft, b, cb) > 1.5 * board_edge_width(sharp, b, cs)
    assert laplacian_sharpness(sharp) > 2 * laplacian_sharpness(soft)
    assert to_gray(cv2.cvtColor(sharp, cv2.COLOR_GRAY2BGR)).shape == sharp.shape
