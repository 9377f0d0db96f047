"""Decoders of YOLO-pose ONNX outputs, the output layout read from the model (never assumed).

Two layouts exist, depending on export options and Ultralytics version (GUIDE section 2):

- grid: ``(1, 4 + nc + K*D, N)``: one column per anchor: box ``cx, cy, w, h`` in input pixels, ``nc`` class
  scores (already sigmoid-ed), then ``K`` keypoints of ``D`` values ``x, y[, conf]`` (conf sigmoid-ed). Needs a
  score filter and non-maximum suppression.
- nms: ``(1, M, 6 + K*D)``: one row per detection after NMS inside the graph (``nms=True`` exports, end-to-end
  models): ``x1, y1, x2, y2, score, class``, then the keypoints; unused rows have score 0.

The layout is chosen from the output shape and the model's ``metadata_props`` (``task``, ``kpt_shape``,
``names``, ``end2end``, ``args``) written by Ultralytics' exporter; an ambiguous or unknown layout is an
:class:`~occpos.errors.InputError`, not a guess.
"""

from __future__ import annotations

import ast
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from occpos.errors import InputError

MAX_DET = 300  # Ultralytics predictor default max_det (ultralytics/cfg/default.yaml)


@dataclass(frozen=True)
class ModelMeta:
    """What Ultralytics' exporter wrote into ``metadata_props`` (fields None where absent)."""

    task: str | None = None
    kpt_shape: tuple[int, int] | None = None
    stride: int | None = None
    imgsz: tuple[int, int] | None = None  # (H, W) as Ultralytics stores it
    num_classes: int | None = None
    end2end: bool | None = None  # True: output already passed NMS (``end2end`` or ``args.nms``)
    license: str | None = None
    raw: Mapping[str, str] | None = None


def _literal(text: str | None) -> Any:
    if text is None:
        return None
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError):
        return text


def parse_metadata(props: Mapping[str, str], where: str = "model") -> ModelMeta:
    """``metadata_props`` strings (as onnxruntime returns them) -> :class:`ModelMeta`."""
    def bad(key: str, expected: str) -> InputError:
        return InputError(f"{where}: metadata '{key}': expected {expected}, got {props.get(key)!r}")

    kpt = _literal(props.get("kpt_shape"))
    if kpt is not None:
        if not (isinstance(kpt, (list, tuple)) and len(kpt) == 2 and all(isinstance(v, int) for v in kpt)
                and kpt[0] > 0 and kpt[1] in (2, 3)):
            raise bad("kpt_shape", "[K, 2] or [K, 3]")
        kpt = (int(kpt[0]), int(kpt[1]))
    stride = _literal(props.get("stride"))
    if stride is not None:
        if isinstance(stride, (list, tuple)) and stride:
            stride = max(stride)
        if not isinstance(stride, (int, float)) or stride <= 0:
            raise bad("stride", "a positive number")
        stride = int(stride)
    imgsz = _literal(props.get("imgsz"))
    if imgsz is not None:
        if isinstance(imgsz, int):
            imgsz = (imgsz, imgsz)
        if not (isinstance(imgsz, (list, tuple)) and len(imgsz) == 2):
            raise bad("imgsz", "[H, W]")
        imgsz = (int(imgsz[0]), int(imgsz[1]))
    names = _literal(props.get("names"))
    nc = len(names) if isinstance(names, (dict, list, tuple)) else None
    end2end = _literal(props.get("end2end"))
    args = _literal(props.get("args"))
    if isinstance(args, dict) and args.get("nms") is True:
        end2end = True
    if end2end is not None and not isinstance(end2end, bool):
        raise bad("end2end", "True or False")
    task = props.get("task")
    return ModelMeta(task=task, kpt_shape=kpt, stride=stride, imgsz=imgsz, num_classes=nc, end2end=end2end,
                     license=props.get("license"), raw=dict(props))


@dataclass(frozen=True)
class OutputLayout:
    """How to read the model output.

    Attributes:
        kind: 'grid' (needs NMS) or 'nms' (rows are final detections).
        num_keypoints: K (17 for COCO).
        keypoint_dims: D, 3 (x, y, conf) or 2 (x, y; conf taken as 1).
        num_classes: nc (1 for person-only pose models).
    """

    kind: str
    num_keypoints: int
    keypoint_dims: int
    num_classes: int

    @property
    def grid_channels(self) -> int:
        return 4 + self.num_classes + self.num_keypoints * self.keypoint_dims

    @property
    def nms_columns(self) -> int:
        return 6 + self.num_keypoints * self.keypoint_dims

    def describe(self) -> str:
        k = f"{self.num_keypoints} keypoints x {self.keypoint_dims}"
        if self.kind == "grid":
            return f"grid (1, {self.grid_channels}, N): box cxcywh + {self.num_classes} class(es) + {k}; NMS here"
        return f"nms (1, M, {self.nms_columns}): box xyxy, score, class + {k}; NMS done in the model"


def _dim(v: Any) -> int | None:
    return int(v) if isinstance(v, (int, np.integer)) and v > 0 else None


def detect_layout(shape: Sequence[Any], meta: ModelMeta, where: str = "model") -> OutputLayout:
    """Output ``shape`` (ints, or str/None for dynamic axes) + metadata -> :class:`OutputLayout`.

    Raises InputError when the model is not a pose model, the shape fits neither layout, or it fits both and
    the metadata does not say which (e.g. nc=2 makes 4+2+51 == 6+51).
    """
    if meta.task is not None and meta.task != "pose":
        raise InputError(f"{where}: metadata task is '{meta.task}', expected a 'pose' model")
    if len(shape) != 3:
        raise InputError(f"{where}: output shape {list(shape)}: expected 3 axes (1, C, N) or (1, M, 6+K*D)")
    d1, d2 = _dim(shape[1]), _dim(shape[2])
    kpts = [meta.kpt_shape] if meta.kpt_shape else [(17, 3), (17, 2)]
    nc = meta.num_classes or 1
    grid = [OutputLayout("grid", k, d, nc) for k, d in kpts if d1 is not None and d1 == 4 + nc + k * d]
    nms = [OutputLayout("nms", k, d, nc) for k, d in kpts if d2 is not None and d2 == 6 + k * d]
    if meta.end2end is True:
        if nms or (d2 is None and meta.kpt_shape):
            return nms[0] if nms else OutputLayout("nms", *meta.kpt_shape, nc)
        raise InputError(f"{where}: metadata says end2end/NMS output but the shape {list(shape)} is not "
                         f"(1, M, 6+K*D) for kpt_shape {kpts[0]}")
    if meta.end2end is False:
        grid = grid[:1]
        nms = []
    if grid and not nms:
        return grid[0]
    if nms and not grid:
        return nms[0]
    if grid and nms:
        raise InputError(f"{where}: output shape {list(shape)} fits both the grid and the NMS layout; the model "
                         "metadata has no 'end2end' to decide")
    raise InputError(f"{where}: output shape {list(shape)} is not a YOLO-pose layout (1, 4+nc+K*D, N) or "
                     f"(1, M, 6+K*D) for kpt_shape {kpts[0] if meta.kpt_shape else '[17, 3]'}, nc={nc}")


@dataclass
class Detections:
    """Decoded people, in network-input pixels until mapped back.

    Attributes:
        boxes: (M, 4) x1, y1, x2, y2.
        scores: (M,) person scores in [0, 1].
        classes: (M,) int class ids.
        keypoints: (M, K, 3) x, y, conf.
    """

    boxes: np.ndarray
    scores: np.ndarray
    classes: np.ndarray
    keypoints: np.ndarray

    def __len__(self) -> int:
        return int(self.scores.shape[0])

    @classmethod
    def empty(cls, k: int) -> Detections:
        return cls(np.zeros((0, 4)), np.zeros(0), np.zeros(0, dtype=np.int64), np.zeros((0, k, 3)))


def _keypoints(flat: np.ndarray, layout: OutputLayout) -> np.ndarray:
    """(M, K*D) -> (M, K, 3); D=2 gets confidence 1."""
    m = flat.shape[0]
    k, d = layout.num_keypoints, layout.keypoint_dims
    kp = flat.reshape(m, k, d).astype(np.float64)
    if d == 2:
        kp = np.concatenate([kp, np.ones((m, k, 1))], axis=2)
    return kp


def nms_boxes(boxes: np.ndarray, scores: np.ndarray, iou: float, classes: np.ndarray | None = None,
              max_det: int = MAX_DET) -> np.ndarray:
    """Greedy non-maximum suppression: (M, 4) xyxy, (M,) scores -> kept indices, best score first.

    A box is dropped when its IoU with a kept, higher-scored box of the same class exceeds ``iou`` (as
    torchvision.ops.nms, used by Ultralytics). Runs cv2.dnn.NMSBoxes (C++); per-class via a coordinate offset.
    """
    import cv2

    if boxes.shape[0] == 0:
        return np.zeros(0, dtype=np.int64)
    b = boxes.astype(np.float64)
    if classes is not None and np.any(classes != classes[0]):
        # Ultralytics' trick: shift each class by a large offset so boxes of different classes never overlap.
        b = b + (classes.astype(np.float64) * 7680.0)[:, None]  # 7680 = Ultralytics max_wh
    xywh = np.c_[b[:, :2], b[:, 2:] - b[:, :2]]
    keep = cv2.dnn.NMSBoxes(xywh.tolist(), scores.astype(np.float64).tolist(), 0.0, float(iou))
    keep = np.asarray(keep, dtype=np.int64).reshape(-1)
    return keep[:max_det]


def decode_grid(output: np.ndarray, layout: OutputLayout, conf: float, iou: float,
                max_det: int = MAX_DET) -> Detections:
    """(1, 4+nc+K*D, N) grid output -> :class:`Detections` (input pixels), score filter before NMS."""
    if output.ndim != 3 or output.shape[1] != layout.grid_channels:
        raise InputError(f"model output shape {list(output.shape)}: expected (1, {layout.grid_channels}, N)")
    pred = output[0]  # (C, N): filter columns first, transpose only the survivors
    nc = layout.num_classes
    cls_scores = pred[4:4 + nc]
    if nc == 1:
        scores, classes = cls_scores[0], np.zeros(pred.shape[1], dtype=np.int64)
    else:
        classes = cls_scores.argmax(axis=0)
        scores = np.take_along_axis(cls_scores, classes[None], axis=0)[0]
    sel = np.flatnonzero(scores > conf)  # Ultralytics keeps score > conf_thres
    if sel.size == 0:
        return Detections.empty(layout.num_keypoints)
    cand = pred[:, sel].T.astype(np.float64)  # (S, C)
    cx, cy, w, h = cand[:, 0], cand[:, 1], cand[:, 2], cand[:, 3]
    boxes = np.stack([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2], axis=1)
    sc, cl = scores[sel].astype(np.float64), classes[sel]
    keep = nms_boxes(boxes, sc, iou, cl, max_det)
    return Detections(boxes[keep], sc[keep], cl[keep], _keypoints(cand[keep, 4 + nc:], layout))


def decode_nms(output: np.ndarray, layout: OutputLayout, conf: float, max_det: int = MAX_DET) -> Detections:
    """(1, M, 6+K*D) post-NMS output -> :class:`Detections` (input pixels), rows with score <= conf dropped."""
    if output.ndim != 3 or output.shape[2] != layout.nms_columns:
        raise InputError(f"model output shape {list(output.shape)}: expected (1, M, {layout.nms_columns})")
    rows = output[0]
    sel = np.flatnonzero(rows[:, 4] > conf)
    if sel.size == 0:
        return Detections.empty(layout.num_keypoints)
    sel = sel[np.argsort(-rows[sel, 4], kind="stable")][:max_det]
    r = rows[sel].astype(np.float64)
    return Detections(r[:, :4], r[:, 4], r[:, 5].astype(np.int64), _keypoints(r[:, 6:], layout))


def decode(output: np.ndarray, layout: OutputLayout, conf: float, iou: float,
           max_det: int = MAX_DET) -> Detections:
    """Dispatch on ``layout.kind``."""
    if layout.kind == "grid":
        return decode_grid(output, layout, conf, iou, max_det)
    return decode_nms(output, layout, conf, max_det)
