"""Chessboard targets: board spec parsing, object points, corner detection and frame quality measures.

A board is described by its INNER corners (columns x rows), as OpenCV counts them: the classic 10 x 7-square
printout is ``9x6``. Corner detection tries ``cv2.findChessboardCornersSB`` (sub-pixel accurate by design) and
falls back to the classic ``cv2.findChessboardCorners`` + ``cv2.cornerSubPix``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from occpos.errors import InputError

# cornerSubPix half window 11 px (a 23x23 window) and criteria as in OpenCV's calibration sample
# (samples/cpp/calibration.cpp: Size(11, 11), EPS+COUNT 30, 0.0001), which produced left_intrinsics.yml.
DEFAULT_SUBPIX_HALF = 11
_SUBPIX_CRIT = (3, 30, 1e-4)
# Adaptive window: half size <= 0.4 x the smallest corner spacing of the view. Measured here on the OpenCV set:
# left02.jpg (21.8 px spacing) gets 1.22 px RMS with the fixed 23x23 window and 0.17 px with an 8 px half window.
ADAPTIVE_FRACTION = 0.4


@dataclass(frozen=True)
class Board:
    """A planar chessboard: ``cols`` x ``rows`` inner corners, ``square`` edge length in metres."""

    cols: int
    rows: int
    square: float

    @property
    def pattern_size(self) -> tuple[int, int]:
        """(cols, rows) as OpenCV's ``patternSize``."""
        return (self.cols, self.rows)

    @property
    def n_corners(self) -> int:
        return self.cols * self.rows

    def object_points(self) -> np.ndarray:
        """(cols*rows, 3) float32 corner positions in metres on the board plane Z = 0, row-major like OpenCV."""
        gx, gy = np.meshgrid(np.arange(self.cols), np.arange(self.rows))
        pts = np.stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)], axis=1) * self.square
        return pts.astype(np.float32)

    def describe(self) -> str:
        return f"{self.cols}x{self.rows} inner corners, {self.square * 1000:.1f} mm squares"


def parse_board(spec: str, square: float) -> Board:
    """``"9x6"`` (inner corners, columns x rows) and a square size in metres -> :class:`Board`."""
    m = re.fullmatch(r"\s*(\d+)\s*[xX*]\s*(\d+)\s*", str(spec))
    if not m:
        raise InputError(f"--board: expected INNER corners as COLSxROWS (e.g. 9x6 for a 10x7-square board), "
                         f"got {spec!r}")
    cols, rows = int(m.group(1)), int(m.group(2))
    if cols < 2 or rows < 2 or cols == rows == 2:
        raise InputError(f"--board: need at least 3x2 inner corners, got {cols}x{rows}")
    if not np.isfinite(square) or square <= 0:
        raise InputError(f"--square: expected a positive square size in metres, got {square}")
    if square > 1.0:
        raise InputError(f"--square: {square} m per square is implausible; the unit is metres (0.025 = 25 mm)")
    return Board(cols, rows, float(square))


def to_gray(image: np.ndarray) -> np.ndarray:
    """(H, W[, 3]) uint8 BGR or gray -> (H, W) uint8 gray."""
    import cv2

    if image.ndim == 3:
        return cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    return image


DETECTORS = ("auto", "sb", "classic")


def detect_corners(gray: np.ndarray, board: Board, detector: str = "auto",
                   subpix_half: int = DEFAULT_SUBPIX_HALF, adaptive: bool = True,
                   fallback: bool = True) -> np.ndarray | None:
    """(H, W) uint8 gray -> (cols*rows, 2) float32 corner pixels (row-major), or None when no board is found.

    ``detector``: ``"classic"`` = ``findChessboardCorners`` (adaptive threshold) + ``cornerSubPix`` with a
    ``2*subpix_half+1`` square window (OpenCV's sample); ``"sb"`` = ``findChessboardCornersSB`` (``EXHAUSTIVE |
    ACCURACY``); ``"auto"`` = classic, then SB where classic finds nothing and ``fallback`` is set (SB costs
    ~2-4 s on a 1080p frame without a board, measured here: keep it for still images, not every video frame).
    The classic detector runs with ``CALIB_CB_FAST_CHECK`` (1080p frame without a board: 1.0 s -> 0.06 s).

    ``adaptive``: shrink the cornerSubPix half window to ``ADAPTIVE_FRACTION`` of the smallest corner spacing
    in this view, so the window never reaches the neighbouring corners of a small or oblique board.
    """

    if detector not in DETECTORS:
        raise InputError(f"--detector: expected one of {', '.join(DETECTORS)}, got {detector!r}")
    if detector == "sb":
        return _detect_sb(gray, board)
    corners = _detect_classic(gray, board, subpix_half, adaptive)
    if corners is None and detector == "auto" and fallback:
        corners = _detect_sb(gray, board)
    return corners


def _detect_sb(gray: np.ndarray, board: Board) -> np.ndarray | None:
    import cv2

    flags = cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY
    ok, corners = cv2.findChessboardCornersSB(gray, board.pattern_size, flags=flags)
    if ok and corners is not None and len(corners) == board.n_corners:
        return corners.reshape(-1, 2).astype(np.float32)
    return None


def subpix_half_for(corners: np.ndarray, board: Board, max_half: int) -> int:
    """(cols*rows, 2) coarse corners -> cornerSubPix half window: min(max_half, 0.4 x smallest spacing)."""
    g = corners.reshape(board.rows, board.cols, 2)
    dx = np.linalg.norm(np.diff(g, axis=1), axis=2).min()
    dy = np.linalg.norm(np.diff(g, axis=0), axis=2).min()
    return int(max(2, min(max_half, np.floor(ADAPTIVE_FRACTION * min(dx, dy)))))


def _detect_classic(gray: np.ndarray, board: Board, subpix_half: int, adaptive: bool = True) -> np.ndarray | None:
    import cv2

    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_FAST_CHECK
    ok, corners = cv2.findChessboardCorners(gray, board.pattern_size, flags=flags)
    if not ok or corners is None or len(corners) != board.n_corners:
        return None
    if subpix_half > 0:
        half = subpix_half_for(corners, board, subpix_half) if adaptive else int(subpix_half)
        win = (half, half)
        corners = cv2.cornerSubPix(gray, corners, win, (-1, -1), _SUBPIX_CRIT)
    return corners.reshape(-1, 2).astype(np.float32)


def laplacian_sharpness(gray: np.ndarray, max_side: int = 640) -> float:
    """Variance of the Laplacian of a (downscaled) gray image: a fast, relative focus/motion-blur measure."""
    import cv2

    h, w = gray.shape[:2]
    s = max(h, w) / max_side
    if s > 1:
        gray = cv2.resize(gray, (int(round(w / s)), int(round(h / s))), interpolation=cv2.INTER_AREA)
    return float(cv2.Laplacian(gray, cv2.CV_64F).var())


def board_edge_width(gray: np.ndarray, board: Board, corners: np.ndarray) -> float:
    """Edge rise width (px, 10 %-90 %) of the detected board, the worse of the two edge directions.

    Measured with ``cv2.estimateChessboardSharpness``.

    About 1-2 px for a sharp image; several px when the board is out of focus or smeared by motion.
    Returns NaN where OpenCV cannot measure it.
    """
    import cv2

    vals = []
    for vertical in (False, True):  # both edge directions: motion blur smears only one of them
        try:
            res = cv2.estimateChessboardSharpness(gray, board.pattern_size, corners.reshape(-1, 1, 2),
                                                  vertical=vertical)
        except cv2.error:
            continue
        vals.append(float(res[0][0]))
    vals = [v for v in vals if np.isfinite(v) and v > 0]
    return max(vals) if vals else float("nan")
