"""Plain test helpers shared by all test folders: ``from testkit import shared_path, look_at_camera``.

(Import these from here, never ``from testkit import ...``: in pytest's prepend import mode the module name
``conftest`` resolves to whichever conftest.py was imported last.)
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = Path(os.environ.get("OCCPOS_SHARED_DATA", REPO.parent / "shared" / "data"))
# the PETS 2009 S2.L1 View_001 video as Debian's opencv-doc installs it (scripts/demo.sh installs that package)
DEBIAN_PETS_VIDEO = Path("/usr/share/doc/opencv-doc/examples/data/vtest.avi")
# files of ../shared/data that are also installed elsewhere on the machine: looked up there when shared is absent
ELSEWHERE: dict[tuple[str, ...], Path] = {("pets2009-s2l1", "video", "vtest.avi"): DEBIAN_PETS_VIDEO}


def shared_path(*parts: str) -> Path:
    """Path inside ../shared/data (or where the demo installs the same file, :data:`ELSEWHERE`); skips the test with
    a message when it is absent."""
    p = SHARED_DATA.joinpath(*parts)
    if p.exists():
        return p
    alt = ELSEWHERE.get(tuple(parts))
    if alt is not None and alt.exists():
        return alt
    where = f" or {alt}" if alt is not None else ""
    pytest.skip(f"shared data not available: {p}{where} (CI provides ../shared/data; set OCCPOS_SHARED_DATA)")


def pets_video() -> Path:
    """The PETS 2009 S2.L1 View_001 video (../shared/data, else Debian's opencv-doc); skips the test without it."""
    return shared_path("pets2009-s2l1", "video", "vtest.avi")


def look_at_camera(center, target, K=None, dist=None, size=(1920, 1080), name="synth"):
    """A posed synthetic camera at ``center`` (m) looking at ``target`` (m), world z up."""
    import cv2

    from occpos.camera.model import Camera

    center = np.asarray(center, float)
    fwd = np.asarray(target, float) - center
    fwd /= np.linalg.norm(fwd)
    right = np.cross(fwd, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    down = np.cross(fwd, right)
    R = np.stack([right, down, fwd])  # rows: camera x, y, z axes in world
    if K is None:
        K = np.array([[1317.08, 0, 989.35], [0, 1324.36, 581.99], [0, 0, 1.0]])  # thesis Appendix A
    if dist is None:
        dist = np.array([-0.3495, 0.1053, 0, 0, 0])  # thesis Appendix A (k1, k2)
    rvec = cv2.Rodrigues(R)[0].ravel()
    tvec = -R @ center
    return Camera(name=name, image_size=size, K=K, dist=dist, rvec=rvec, tvec=tvec)
