"""The evaluate plots: the landmark plot's labels never overlap (issue 15), every landmark is named."""

from __future__ import annotations

import numpy as np

from occpos.evaluate.plots import Panel, free_spot, landmark_labels, plot_landmarks


def _res(n_lm: int = 8, spacing: float = 0.15, visits: int = 3) -> dict:
    """Landmarks close together (``spacing`` m apart, on a 10 m plot: ~10 px), each visited ``visits`` times."""
    lms = {f"L{i}": np.array([2.0 + spacing * i, 3.0 + 0.5 * spacing * (i % 2)]) for i in range(n_lm)}
    lms["far"] = np.array([9.0, 9.0])
    rows = [{"landmark": k, "truth_x": float(v[0]), "truth_y": float(v[1]), "x": float(v[0]) + 0.02 * j,
             "y": float(v[1]), "error": 0.02 * j + 0.001, "error_x": 0.02 * j, "error_y": 0.0, "n": 10}
            for k, v in lms.items() for j in range(visits)]
    return {"landmarks": lms, "rows": rows}


def _disjoint(boxes: np.ndarray) -> bool:
    a, b = boxes[:, None, :], boxes[None, :, :]
    hit = (a[..., 0] < b[..., 2]) & (b[..., 0] < a[..., 2]) & (a[..., 1] < b[..., 3]) & (b[..., 1] < a[..., 3])
    return not (hit & ~np.eye(len(boxes), dtype=bool)).any()


def test_landmark_labels_do_not_overlap():
    res = _res()
    img = np.full((820, 900, 3), 255, np.uint8)
    p = Panel(img, (80, 70, 870, 760), (0.0, 10.0), (0.0, 10.0), equal=True)
    labels = landmark_labels(res, p)
    texts = [t for t, _, _, _ in labels]
    boxes = np.array([b for _, _, b, _ in labels])
    assert _disjoint(boxes)
    assert set(res["landmarks"]) <= set(texts)            # every landmark named
    assert sum(t.endswith(" m") for t in texts) >= 20      # most of the 27 visit errors placed
    marks = np.array([[u - 8, v - 8, u + 8, v + 8] for u, v in (p.px(*xy) for xy in res["landmarks"].values())])
    assert _disjoint(np.vstack([marks[:1], boxes]))        # labels clear of the markers too


def test_free_spot_none_when_full():
    taken = np.array([[0.0, 0.0, 200.0, 200.0]])
    assert free_spot((100.0, 100.0), (20, 10), taken, (0, 0, 200, 200)) is None
    box = free_spot((100.0, 100.0), (20, 10), np.empty((0, 4)), (0, 0, 200, 200))
    assert box is not None and box[0] >= 100 and box[3] <= 100  # up-right of the anchor first


def test_plot_landmarks_writes_png(tmp_path):
    import cv2

    out = plot_landmarks(_res(), tmp_path / "lm.png")
    img = cv2.imread(str(out))
    assert img.shape == (820, 900, 3) and (img < 128).any()
