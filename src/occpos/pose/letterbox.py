"""Letterbox preprocessing of YOLO-style models, and its inverse for boxes and keypoints.

The model sees the image resized by one scale ``r`` (aspect ratio kept), padded on both sides with the value 114
to the network input, converted BGR -> RGB, /255, NCHW float32. This is Ultralytics' ``LetterBox(center=True)``
(ultralytics/data/augment.py), including its rounding of the padding (``round(d -/+ 0.1)``), so that results match
its predictor within float noise (checked by scripts/compare_pose_reference.py).

Two ways to choose the network input:

- ``auto=False``: exactly ``size`` = (W, H) (a static-shape model needs this);
- ``auto=True`` (Ultralytics' minimal rectangle): the resized image padded only up to the next multiple of
  ``stride`` on each axis, which saves compute on images (or ROI crops) whose aspect ratio differs from ``size``.

``scale`` overrides ``r``: a region of interest cropped from a frame is processed at the scale the whole frame
would have had, so small people keep the pixel size the model saw them at (GUIDE section 2, small people).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

PAD_VALUE = 114  # Ultralytics LetterBox default fill (ultralytics/data/augment.py)


@dataclass(frozen=True)
class Letterbox:
    """Geometry of one letterbox transform: ``x_input = x_image * gain_x + pad_x`` (same for y).

    Attributes:
        scale: requested resize factor r (input pixels per image pixel).
        pad_x, pad_y: left and top padding in input pixels.
        input_size: (W, H) of the network input.
        image_size: (w, h) of the image that was letterboxed (the ROI crop, when one is used).
    """

    scale: float
    pad_x: int
    pad_y: int
    input_size: tuple[int, int]
    image_size: tuple[int, int]

    @property
    def resized_size(self) -> tuple[int, int]:
        """(w', h') of the image after resizing, before padding: each side rounded (as Ultralytics)."""
        w, h = self.image_size
        return max(int(round(w * self.scale)), 1), max(int(round(h * self.scale)), 1)

    @property
    def gains(self) -> tuple[float, float]:
        """Actual (gain_x, gain_y) = resized / original per axis (Ultralytics ops.scale_boxes, 8.4)."""
        (rw, rh), (w, h) = self.resized_size, self.image_size
        return rw / w, rh / h

    def to_image(self, xy: np.ndarray) -> np.ndarray:
        """(..., 2) input pixels -> (..., 2) image pixels (inverse of the letterbox), new array."""
        gx, gy = self.gains
        out = np.array(xy, dtype=np.float64, copy=True)
        out[..., 0] = (out[..., 0] - self.pad_x) / gx
        out[..., 1] = (out[..., 1] - self.pad_y) / gy
        return out


def plan_letterbox(image_size: tuple[int, int], size: tuple[int, int], stride: int = 32, auto: bool = False,
                   scale: float | None = None) -> Letterbox:
    """The letterbox geometry for an image of ``image_size`` = (w, h) into ``size`` = (W, H).

    With ``scale`` given, ``size`` is ignored and the input is the scaled image padded up to multiples of
    ``stride`` (as with ``auto``).
    """
    w, h = (int(v) for v in image_size)
    W, H = (int(v) for v in size)
    if w <= 0 or h <= 0:
        raise ValueError(f"image size must be positive, got {w}x{h}")
    r = min(W / w, H / h) if scale is None else float(scale)
    if r <= 0:
        raise ValueError(f"letterbox scale must be positive, got {r}")
    new_w, new_h = max(int(round(w * r)), 1), max(int(round(h * r)), 1)
    if auto or scale is not None:
        W = int(math.ceil(new_w / stride) * stride)
        H = int(math.ceil(new_h / stride) * stride)
    dw, dh = (W - new_w) / 2, (H - new_h) / 2
    left, top = int(round(dw - 0.1)), int(round(dh - 0.1))  # Ultralytics LetterBox rounding
    return Letterbox(scale=r, pad_x=left, pad_y=top, input_size=(W, H), image_size=(w, h))


def apply_letterbox(image_bgr: np.ndarray, lb: Letterbox) -> np.ndarray:
    """(h, w, 3) uint8 BGR -> (1, 3, H, W) float32 RGB in [0, 1], letterboxed as ``lb`` says."""
    import cv2

    h, w = image_bgr.shape[:2]
    if (w, h) != lb.image_size:
        raise ValueError(f"image is {w}x{h}, letterbox planned for {lb.image_size[0]}x{lb.image_size[1]}")
    W, H = lb.input_size
    new_w, new_h = lb.resized_size
    img = image_bgr
    if (new_w, new_h) != (w, h):
        img = cv2.resize(img, (new_w, new_h), interpolation=cv2.INTER_LINEAR)  # Ultralytics: INTER_LINEAR
    right, bottom = W - new_w - lb.pad_x, H - new_h - lb.pad_y
    if lb.pad_x or lb.pad_y or right or bottom:
        img = cv2.copyMakeBorder(img, lb.pad_y, bottom, lb.pad_x, right, cv2.BORDER_CONSTANT,
                                 value=(PAD_VALUE, PAD_VALUE, PAD_VALUE))
    # One fused pass: BGR->RGB channel flip, HWC->CHW, uint8 -> float32 /255 (Ultralytics: im /= 255).
    blob = np.empty((1, 3, H, W), dtype=np.float32)
    np.divide(img[:, :, ::-1].transpose(2, 0, 1), np.float32(255.0), out=blob[0], casting="unsafe")
    return blob


def letterbox(image_bgr: np.ndarray, size: tuple[int, int], stride: int = 32, auto: bool = False,
              scale: float | None = None) -> tuple[np.ndarray, Letterbox]:
    """Plan and apply: (h, w, 3) uint8 BGR -> ((1, 3, H, W) float32 blob, :class:`Letterbox`)."""
    h, w = image_bgr.shape[:2]
    lb = plan_letterbox((w, h), size, stride=stride, auto=auto, scale=scale)
    return apply_letterbox(image_bgr, lb), lb
