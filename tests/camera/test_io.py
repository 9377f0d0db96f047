import numpy as np
import pytest

from occpos import Camera
from occpos.camera.io import load_camera, save_camera
from occpos.errors import InputError


def _same(a: Camera, b: Camera) -> None:
    assert a.name == b.name and a.image_size == b.image_size
    np.testing.assert_allclose(a.K, b.K)
    np.testing.assert_allclose(a.dist, b.dist)
    np.testing.assert_allclose(a.rvec, b.rvec)
    np.testing.assert_allclose(a.tvec, b.tvec)


@pytest.mark.parametrize("ext", [".yaml", ".toml", ".xml", ".yml"])
def test_roundtrip_formats(tmp_path, thesis_camera, ext):
    path = tmp_path / f"cam{ext}"
    fmt = "opencv" if ext == ".yml" else None
    save_camera(thesis_camera, path, fmt=fmt)
    _same(load_camera(path), thesis_camera)


def test_minimal_yaml_form(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("name: cam0\nimage_size: [1920, 1080]\nK: [[1000, 0, 960], [0, 1000, 540], [0, 0, 1]]\n"
                 "dist: [0.1, 0, 0, 0, 0]\nrvec: [0, 0, 0]\ntvec: [0, 0, 3]\n")
    cam = Camera.load(p)
    assert cam.name == "cam0" and cam.image_size == (1920, 1080)
    np.testing.assert_allclose(cam.center, [0, 0, -3])


@pytest.mark.parametrize("text, match", [
    ("name: c\nimage_size: [10, 10]\nK: [[1, 0, 0], [0, 1, 0]]\n", "K: expected 3x3"),
    ("name: c\nimage_size: [10, 10]\nK: [[1,0,0],[0,1,0],[0,0,1]]\nfoo: 1\n", "unknown key"),
    ("name: c\nK: [[1,0,0],[0,1,0],[0,0,1]]\n", "missing required key 'image_size'"),
    ("name: c\nimage_size: [10, 10]\nK: [[1,0,0],[0,1,0],[0,0,1]]\nrvec: [0,0,0]\n", "together"),
    ("name: c\nimage_size: [10.5, 10]\nK: [[1,0,0],[0,1,0],[0,0,1]]\n", "whole pixels"),
    ("name: [c\n", "not valid YAML"),
])
def test_bad_yaml(tmp_path, text, match):
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    with pytest.raises(InputError, match=match) as exc:
        load_camera(p)
    assert str(p) in str(exc.value)


def test_reads_opencv_reference_file(shared_data):
    cam = load_camera(shared_data("opencv-chessboard", "left_intrinsics.yml"))
    assert cam.image_size == (640, 480)
    assert cam.K[0, 0] == pytest.approx(535.9157, abs=1e-3)
    assert cam.dist.size == 5 and not cam.has_pose
    assert cam.calibration["intrinsics"]["rms_px"] == pytest.approx(0.3926, abs=1e-4)


def test_multi_camera_toml_needs_name(tmp_path, thesis_camera):
    from dataclasses import replace

    from occpos.camera.io import format_toml

    p = tmp_path / "calib.toml"
    p.write_text(format_toml([thesis_camera, replace(thesis_camera, name="other")]))
    with pytest.raises(InputError, match="holds 2 cameras"):
        load_camera(p)
    assert load_camera(p, name="other").name == "other"


def test_cli_convert_and_show(tmp_path, thesis_camera):
    from occpos.cli import main

    src = tmp_path / "c.yaml"
    thesis_camera.save(src)
    assert main(["camera", "convert", str(src), str(tmp_path / "c.toml")]) == 0
    assert main(["camera", "show", str(tmp_path / "c.toml")]) == 0
    assert main(["camera", "show", str(tmp_path / "missing.yaml")]) == 3
