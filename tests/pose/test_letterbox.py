"""Letterbox geometry, pixel layout and inverse mapping (Ultralytics LetterBox conventions)."""

from __future__ import annotations

import numpy as np
import pytest

from occpos.pose.letterbox import PAD_VALUE, letterbox, plan_letterbox


def test_plan_exact_fit_has_no_padding():
    lb = plan_letterbox((768, 576), (1280, 960))
    assert lb.input_size == (1280, 960)
    assert (lb.pad_x, lb.pad_y) == (0, 0)
    assert lb.scale == pytest.approx(1280 / 768)


def test_plan_pads_centred_to_exact_size():
    lb = plan_letterbox((768, 576), (640, 640))
    assert lb.input_size == (640, 640)
    assert lb.resized_size == (640, 480)
    assert (lb.pad_x, lb.pad_y) == (0, 80)


def test_plan_auto_pads_to_stride_only():
    lb = plan_letterbox((810, 1080), (1280, 960), stride=32, auto=True)
    assert lb.resized_size == (720, 960)
    assert lb.input_size == (736, 960)  # 720 -> next multiple of 32
    assert lb.pad_x == 8 and lb.pad_y == 0


def test_plan_with_scale_keeps_scale_and_stride():
    lb = plan_letterbox((700, 300), (1280, 960), stride=32, scale=1280 / 768)
    assert lb.scale == pytest.approx(1280 / 768)
    w, h = lb.input_size
    assert w % 32 == 0 and h % 32 == 0
    rw, rh = lb.resized_size
    assert rw == round(700 * 1280 / 768) and rh == round(300 * 1280 / 768)
    assert 0 <= w - rw < 32 and 0 <= h - rh < 32


def test_blob_is_rgb_scaled_and_padded_with_114():
    img = np.zeros((60, 80, 3), np.uint8)
    img[:] = (255, 0, 0)  # pure blue in BGR
    blob, lb = letterbox(img, (96, 96))
    assert blob.shape == (1, 3, 96, 96) and blob.dtype == np.float32
    y = lb.pad_y + lb.resized_size[1] // 2
    x = lb.pad_x + lb.resized_size[0] // 2
    assert blob[0, :, y, x] == pytest.approx([0.0, 0.0, 1.0])  # R, G, B
    assert lb.pad_y > 0
    assert blob[0, :, 0, x] == pytest.approx([PAD_VALUE / 255] * 3)


@pytest.mark.parametrize("size,auto", [((640, 640), False), ((1280, 960), True), ((320, 320), False)])
def test_inverse_maps_a_dot_back(size, auto):
    rng = np.random.default_rng(3)
    img = np.zeros((480, 720, 3), np.uint8)
    u, v = rng.integers(50, 670), rng.integers(50, 430)
    img[v - 2:v + 3, u - 2:u + 3] = 255
    blob, lb = letterbox(img, size, auto=auto)
    plane = blob[0, 0]
    ys, xs = np.nonzero(plane > 0.5)
    w = plane[ys, xs]
    centre_in = np.array([(xs * w).sum() / w.sum(), (ys * w).sum() / w.sum()])
    back = lb.to_image(centre_in)
    # Ultralytics' mapping ignores the half-pixel shift of cv2.resize: error <= 0.5 px * |1/scale - 1| + blur
    assert np.abs(back - [u, v]).max() < 1.0 + 0.5 * abs(1 / lb.scale - 1)


def test_rejects_mismatched_image():
    from occpos.pose.letterbox import apply_letterbox

    lb = plan_letterbox((100, 100), (64, 64))
    with pytest.raises(ValueError):
        apply_letterbox(np.zeros((50, 100, 3), np.uint8), lb)
