"""Output-layout detection from shape + metadata, and the grid / NMS decoders on synthetic tensors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from occpos.errors import InputError
from occpos.pose.decode import (
    ModelMeta,
    OutputLayout,
    decode_grid,
    decode_nms,
    detect_layout,
    nms_boxes,
    parse_metadata,
)

MANIFEST = Path(__file__).resolve().parents[2] / "src" / "occpos" / "data" / "yolo11n-pose.json"


@pytest.fixture
def real_props():
    """metadata_props exactly as Ultralytics' exporter wrote them into the bundled model."""
    return json.loads(MANIFEST.read_text())["metadata_props"]


def test_parse_real_metadata(real_props):
    m = parse_metadata(real_props)
    assert m.task == "pose" and m.kpt_shape == (17, 3) and m.stride == 32 and m.num_classes == 1
    assert m.end2end is False and m.imgsz == (640, 640)
    assert "AGPL" in m.license


def test_nms_export_flag_read_from_args(real_props):
    props = dict(real_props, args=real_props["args"].replace("'nms': False", "'nms': True"))
    assert parse_metadata(props).end2end is True


def test_bad_metadata_is_one_line_error():
    with pytest.raises(InputError, match="kpt_shape"):
        parse_metadata({"kpt_shape": "[17, 5]"}, "m.onnx")


def test_layout_grid_and_nms_from_real_shapes(real_props):
    m = parse_metadata(real_props)
    lay = detect_layout(["batch", 56, "anchors"], m)
    assert lay == OutputLayout("grid", 17, 3, 1)
    props = dict(real_props, args=real_props["args"].replace("'nms': False", "'nms': True"))
    assert detect_layout(["batch", 300, 57], parse_metadata(props)).kind == "nms"


def test_layout_from_shape_alone():
    assert detect_layout([1, 56, 8400], ModelMeta()).kind == "grid"
    assert detect_layout([1, 300, 57], ModelMeta()).kind == "nms"
    lay = detect_layout([1, 39, 8400], ModelMeta())  # 4 + 1 + 17*2: keypoints without confidence
    assert lay.keypoint_dims == 2


def test_layout_refuses_wrong_or_ambiguous():
    with pytest.raises(InputError, match="task"):
        detect_layout([1, 84, 8400], ModelMeta(task="detect"))
    with pytest.raises(InputError, match="not a YOLO-pose layout"):
        detect_layout([1, 84, 8400], ModelMeta())
    with pytest.raises(InputError, match="both"):  # nc=2: 4 + 2 + 51 == 6 + 51
        detect_layout([1, 57, 57], ModelMeta(kpt_shape=(17, 3), num_classes=2))
    with pytest.raises(InputError, match="end2end"):
        detect_layout([1, 56, 8400], ModelMeta(kpt_shape=(17, 3), end2end=True))


def _grid(people, n_anchors=200, k=17, d=3, seed=0):
    """Synthetic (1, 4+1+K*D, N) output; people: list of (cx, cy, w, h, score) placed at random anchors."""
    rng = np.random.default_rng(seed)
    out = np.zeros((1, 5 + k * d, n_anchors), np.float32)
    out[0, :4] = rng.uniform(10, 50, (4, n_anchors))
    out[0, 4] = rng.uniform(0, 0.2, n_anchors)  # background anchors below conf
    cols = rng.choice(n_anchors, len(people), replace=False)
    kps = []
    for col, (cx, cy, w, h, s) in zip(cols, people, strict=True):
        out[0, :5, col] = (cx, cy, w, h, s)
        kp = np.c_[rng.uniform(cx - w / 2, cx + w / 2, k), rng.uniform(cy - h / 2, cy + h / 2, k),
                   rng.uniform(0, 1, k)][:, :d]
        out[0, 5:, col] = kp.ravel()
        kps.append(kp)
    return out, cols, kps


def test_decode_grid_filters_nms_and_maps_columns():
    people = [(100, 100, 40, 80, 0.9), (102, 101, 40, 80, 0.7), (300, 200, 30, 60, 0.5), (500, 50, 20, 40, 0.3)]
    out, cols, kps = _grid(people)
    lay = OutputLayout("grid", 17, 3, 1)
    det = decode_grid(out, lay, conf=0.4, iou=0.6)
    # #2 overlaps #1 (IoU ~0.9) and is suppressed; #4 is below conf
    assert len(det) == 2
    np.testing.assert_allclose(det.scores, [0.9, 0.5], rtol=1e-6)
    np.testing.assert_allclose(det.boxes[0], [80, 60, 120, 140], atol=1e-4)
    np.testing.assert_allclose(det.keypoints[0], kps[0], atol=1e-4)
    np.testing.assert_allclose(det.keypoints[1], kps[2], atol=1e-4)
    assert len(decode_grid(out, lay, conf=0.95, iou=0.6)) == 0


def test_decode_grid_two_dim_keypoints_get_confidence_one():
    out, _, kps = _grid([(100, 100, 40, 80, 0.9)], d=2)
    det = decode_grid(out, OutputLayout("grid", 17, 2, 1), conf=0.5, iou=0.6)
    assert det.keypoints.shape == (1, 17, 3)
    np.testing.assert_allclose(det.keypoints[0, :, :2], kps[0], atol=1e-4)
    assert np.all(det.keypoints[0, :, 2] == 1.0)


def test_decode_grid_rejects_wrong_shape():
    with pytest.raises(InputError, match="expected"):
        decode_grid(np.zeros((1, 57, 10), np.float32), OutputLayout("grid", 17, 3, 1), 0.25, 0.6)


def test_decode_nms_layout():
    rows = np.zeros((1, 300, 57), np.float32)
    rng = np.random.default_rng(1)
    kp = rng.uniform(0, 100, (3, 51)).astype(np.float32)
    rows[0, 0] = [10, 20, 50, 120, 0.6, 0, *kp[0]]
    rows[0, 1] = [200, 20, 250, 120, 0.9, 0, *kp[1]]
    rows[0, 2] = [300, 20, 350, 120, 0.2, 0, *kp[2]]  # below conf
    det = decode_nms(rows, OutputLayout("nms", 17, 3, 1), conf=0.25)
    assert len(det) == 2
    np.testing.assert_allclose(det.scores, [0.9, 0.6], rtol=1e-6)  # best first
    np.testing.assert_allclose(det.boxes[0], [200, 20, 250, 120])
    np.testing.assert_allclose(det.keypoints[1].ravel(), kp[0], rtol=1e-6)


def _greedy_nms(boxes, scores, thr):
    order = np.argsort(-scores)
    keep = []
    for i in order:
        ok = True
        for j in keep:
            lt = np.maximum(boxes[i, :2], boxes[j, :2])
            rb = np.minimum(boxes[i, 2:], boxes[j, 2:])
            inter = np.prod(np.clip(rb - lt, 0, None))
            a = np.prod(boxes[i, 2:] - boxes[i, :2]) + np.prod(boxes[j, 2:] - boxes[j, :2]) - inter
            if inter / a > thr:
                ok = False
                break
        if ok:
            keep.append(i)
    return keep


def test_nms_matches_reference_greedy():
    rng = np.random.default_rng(7)
    xy = rng.uniform(0, 200, (150, 2))
    wh = rng.uniform(10, 60, (150, 2))
    boxes = np.c_[xy, xy + wh]
    scores = rng.uniform(0.3, 1.0, 150)
    for thr in (0.3, 0.6):
        assert list(nms_boxes(boxes, scores, thr)) == _greedy_nms(boxes, scores, thr)


def test_nms_is_per_class():
    boxes = np.array([[0, 0, 10, 10], [0, 0, 10, 10.0]])
    assert len(nms_boxes(boxes, np.array([0.9, 0.8]), 0.5, classes=np.array([0, 0]))) == 1
    assert len(nms_boxes(boxes, np.array([0.9, 0.8]), 0.5, classes=np.array([0, 1]))) == 2
