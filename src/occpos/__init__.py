"""occpos: where people stand on the floor, in metres, from calibrated RGB cameras.

The public API is imported lazily so that ``occpos --help`` stays fast::

    from occpos import Camera
    cam = Camera.load("calib/pets2009_view001.yaml")
    floor = cam.backproject(uv, 0.0)      # (N, 2) pixels -> (N, 3) metres on Z = 0
"""

from __future__ import annotations

__version__ = "0.1.0"
__all__ = ["Camera", "__version__"]


def __getattr__(name: str):
    if name == "Camera":
        from occpos.camera.model import Camera

        return Camera
    raise AttributeError(f"module 'occpos' has no attribute {name!r}")
