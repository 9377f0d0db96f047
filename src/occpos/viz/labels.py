"""Text labels that never overlap (maps, overlays): each label goes to the first free spot on rings around its
anchor, inside the drawing area; a label with no free spot is left out rather than drawn over another.

Boxes are pixels ``(x0, y0, x1, y1)`` with x0 < x1, y0 < y1 (u right, v down); two boxes overlap when their
interiors intersect (touching edges do not).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

FONT = cv2.FONT_HERSHEY_SIMPLEX
_RINGS = (5.0, 12.0, 22.0, 36.0, 54.0, 76.0)   # px from the anchor: the near rings first
_ANGLES = np.radians([-45, 45, 0, 180, -90, 90, -135, 135])  # up-right first (v down: -45 deg is up-right)
_PAD = 2  # px of free space kept around every label
# the candidate spots of :func:`candidates`: per ring, 8 directions, then above / below shifted left / right
_R = np.repeat(np.asarray(_RINGS), len(_ANGLES) + 4)
_A = np.tile(np.concatenate([_ANGLES, np.radians([-90, -90, 90, 90])]), len(_RINGS))
_DX, _DY = np.cos(_A), np.sin(_A)
_SHIFT = np.tile(np.concatenate([np.zeros(len(_ANGLES)), [1, -1, 1, -1]]), len(_RINGS))


@dataclass
class Label:
    """One text to place: anchor (u, v) px (the thing it names), BGR colour."""

    text: str
    anchor: tuple[float, float]
    colour: tuple[int, int, int]


def text_size(text: str, scale: float, thickness: int = 1) -> tuple[int, int]:
    """(w, h) px of ``text`` in :data:`FONT` (h includes the baseline)."""
    (w, h), base = cv2.getTextSize(text, FONT, scale, thickness)
    return int(w), int(h + base)


def put_outlined(img: np.ndarray, text: str, org: tuple[int, int], scale: float, colour: tuple[int, int, int],
                 halo: tuple[int, int, int]) -> None:
    """``text`` at ``org`` (baseline, px) with a 1 px ``halo`` outline: the same glyphs shifted by 1 px left,
    right, up and down (OpenCV 5's fonts grow wider with the thickness, so a thick halo would not fit the text)."""
    for dx, dy in ((-1, 0), (1, 0), (0, -1), (0, 1)):
        cv2.putText(img, text, (org[0] + dx, org[1] + dy), FONT, scale, halo, 1, cv2.LINE_AA)
    cv2.putText(img, text, org, FONT, scale, colour, 1, cv2.LINE_AA)


def overlaps(box: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """(4,) or (K, 4) boxes vs (M, 4) boxes -> (K, M) bool: interiors intersect."""
    a, b = np.atleast_2d(box)[:, None, :], np.asarray(boxes, float).reshape(-1, 4)[None, :, :]
    return (a[..., 0] < b[..., 2]) & (b[..., 0] < a[..., 2]) & (a[..., 1] < b[..., 3]) & (b[..., 1] < a[..., 3])


def candidates(anchor: np.ndarray | Sequence[float], size: tuple[int, int]) -> np.ndarray:
    """(K, 4) boxes of a (w, h) px label around ``anchor``, nearest ring first: on each ring the box's near edge at
    that distance in each of 8 directions, then above and below with the box's left or right end at the anchor
    (room for a long label near the area's side)."""
    w, h = size
    x0 = anchor[0] + _DX * _R - w / 2 + _DX * w / 2 + _SHIFT * (w / 2 - 2)
    y0 = anchor[1] + _DY * _R - h / 2 + _DY * h / 2
    return np.column_stack([x0, y0, x0 + w, y0 + h])


def place_labels(anchors: np.ndarray, sizes: Sequence[tuple[int, int]], bounds: tuple[float, float, float, float],
                 blocked: np.ndarray | None = None) -> np.ndarray:
    """(N, 2) anchors px, N (w, h) sizes px, area (x0, y0, x1, y1) px -> (N, 4) boxes, NaN where a label has no
    free spot. Labels are placed in the order given (put the important ones first); ``blocked`` (M, 4) boxes are
    kept free too."""
    taken = np.empty((0, 4)) if blocked is None else np.asarray(blocked, float).reshape(-1, 4)
    out = np.full((len(sizes), 4), np.nan)
    for i, (anchor, size) in enumerate(zip(np.asarray(anchors, float).reshape(-1, 2), sizes, strict=True)):
        cand = candidates(anchor, size)
        inside = ((cand[:, 0] >= bounds[0]) & (cand[:, 1] >= bounds[1]) & (cand[:, 2] <= bounds[2])
                  & (cand[:, 3] <= bounds[3]))
        padded = cand + [-_PAD, -_PAD, _PAD, _PAD]
        free = inside & ~overlaps(padded, taken).any(axis=1) if len(taken) else inside
        if free.any():
            out[i] = cand[int(np.argmax(free))]
            taken = np.vstack([taken, out[i]])
    return out


def draw_labels(img: np.ndarray, labels: Sequence[Label], scale: float = 0.5,
                bounds: tuple[float, float, float, float] | None = None, blocked: np.ndarray | None = None,
                halo: tuple[int, int, int] = (255, 255, 255)) -> np.ndarray:
    """Place and draw ``labels`` (text with a 1 px ``halo`` outline; a thin leader line from the anchor when the label
    sits beyond the first ring); returns the (N, 4) boxes (NaN: left out for lack of room)."""
    if not labels:
        return np.empty((0, 4))
    h, w = img.shape[:2]
    sizes = [text_size(lb.text, scale) for lb in labels]
    anchors = np.array([lb.anchor for lb in labels], float)
    boxes = place_labels(anchors, sizes, bounds or (0, 0, w, h), blocked)
    for lb, box, anchor in zip(labels, boxes, anchors, strict=True):
        if not np.isfinite(box).all():
            continue
        near = np.clip(anchor, box[:2], box[2:])
        if np.hypot(*(near - anchor)) > _RINGS[1]:
            cv2.line(img, tuple(int(v) for v in anchor), tuple(int(v) for v in near), lb.colour, 1, cv2.LINE_AA)
        above = cv2.getTextSize(lb.text, FONT, scale, 1)[0][1]  # px above the baseline
        org = (int(round(box[0])), int(round(box[1])) + above)
        put_outlined(img, lb.text, org, scale, lb.colour, halo)
    return boxes
