"""Label placement: crowded labels never overlap and stay inside the area; no room -> left out, not overlapped."""

from __future__ import annotations

import numpy as np

from occpos.viz.labels import Label, draw_labels, overlaps, place_labels


def _no_overlap(b: np.ndarray) -> bool:
    return not (overlaps(b, b) & ~np.eye(len(b), dtype=bool)).any()


def test_crowded_labels_are_spread_without_overlap():
    anchors = np.full((25, 2), 200.0) + np.random.default_rng(1).normal(0, 3, (25, 2))
    boxes = place_labels(anchors, [(30, 14)] * 25, (0, 0, 400, 400))
    ok = np.isfinite(boxes).all(axis=1)
    assert ok.sum() >= 20 and _no_overlap(boxes[ok])
    assert (boxes[ok, :2] >= 0).all() and (boxes[ok, 2:] <= 400).all()


def test_no_room_means_left_out():
    boxes = place_labels(np.array([[20.0, 12.0], [20.0, 12.0]]), [(40, 14), (40, 14)], (0, 0, 60, 30))
    assert np.isfinite(boxes[0]).all() and not np.isfinite(boxes[1]).any()


def test_blocked_boxes_are_kept_free():
    blocked = np.array([[0.0, 0.0, 100.0, 100.0]])
    boxes = place_labels(np.array([[50.0, 50.0]]), [(20, 10)], (0, 0, 300, 300), blocked)
    assert np.isfinite(boxes).all() and not overlaps(boxes, blocked).any()


def test_draw_labels_draws_in_the_box():
    img = np.zeros((100, 200, 3), np.uint8)
    boxes = draw_labels(img, [Label("12", (100.0, 50.0), (0, 255, 0))], scale=0.5)
    x0, y0, x1, y1 = boxes[0].round().astype(int)
    assert img[y0:y1, x0:x1, 1].max() == 255 and img[:, :x0 - 3].max() == 0
