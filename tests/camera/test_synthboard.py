"""The synthetic board renderer puts the corners where K, dist and the pose project them."""

from __future__ import annotations

import cv2
import numpy as np

from occpos.camera.board import Board, detect_corners, to_gray
from occpos.camera.synthboard import render_board_video

K = np.array([[600.0, 0, 320.0], [0, 600.0, 240.0], [0, 0, 1]])
DIST = np.array([-0.25, 0.07, 0.0, 0.0, 0.0])


def test_rendered_corners_match_projection(tmp_path):
    path = tmp_path / "b.avi"
    poses, smeared = render_board_video(path, K, DIST, n_views=4, seed=1, noise=0.0, n_dup=1, n_smear=0)
    assert len(poses) == 4 and smeared == set()
    board = Board(9, 6, 0.03)
    cap = cv2.VideoCapture(str(path))
    frames = []
    while True:
        ok, img = cap.read()
        if not ok:
            break
        frames.append(img)
    cap.release()
    assert len(frames) == 8 and frames[0].shape == (480, 640, 3)
    for k, (rvec, tvec) in enumerate(poses):
        c = detect_corners(to_gray(frames[2 * k]), board)
        assert c is not None
        proj = cv2.projectPoints(board.object_points().astype(float), rvec, tvec, K, DIST)[0].reshape(-1, 2)
        err = min(np.linalg.norm(c - proj, axis=1).mean(), np.linalg.norm(c[::-1] - proj, axis=1).mean())
        assert err < 0.3, (k, err)   # px, mean over corners (blur, MJPG, oblique views; measured 0.03-0.23)
