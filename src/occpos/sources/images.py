"""Image folders and globs: one image per frame, in natural order (``img2`` before ``img10``).

Source specs:

* a folder: every file in it with an image extension (:data:`IMAGE_EXTENSIONS`, case-insensitive), not recursive;
* a glob pattern (contains ``*``, ``?`` or ``[``), e.g. ``'frames/cam1_*.png'`` (quote it in the shell); only
  matches with an image extension are used;
* a single image file (a one-frame sequence).

``Frame.time`` is ``index / fps`` (images carry no time stamps; fps 1 when not given, so pass ``fps``).
All images must have the size of the first (a camera's calibration holds for one size); a different size or an
unreadable image raises :class:`~occpos.errors.SourceError` naming the file, after the frames before it.
"""

from __future__ import annotations

import glob
import re
from pathlib import Path

import numpy as np

from occpos.errors import SourceError
from occpos.sources.base import FrameSource

# Formats cv2.imread decodes in the opencv-python wheels (OpenCV imgcodecs documentation).
IMAGE_EXTENSIONS = frozenset({".jpg", ".jpeg", ".jpe", ".png", ".bmp", ".dib", ".tif", ".tiff", ".webp",
                              ".pbm", ".pgm", ".ppm", ".pnm", ".jp2", ".exr", ".hdr", ".pic", ".sr", ".ras"})
GLOB_CHARS = frozenset("*?[")

_DIGITS = re.compile(r"(\d+)")


def natural_key(name: str) -> tuple:
    """Sort key comparing digit runs as numbers: ``img2.png`` < ``img10.png`` (ties broken by the text)."""
    parts = _DIGITS.split(name)
    return tuple((0, int(s), "") if i % 2 else (1, 0, s.lower()) for i, s in enumerate(parts) if s), name


def is_glob(spec: str) -> bool:
    return any(c in GLOB_CHARS for c in spec)


def list_images(spec: str | Path) -> list[Path]:
    """Image files of a folder or glob, naturally sorted; SourceError when there are none."""
    spec_s = str(spec)
    if is_glob(spec_s):
        matches = [Path(f) for f in glob.glob(spec_s) if Path(f).is_file()]
        if not matches:
            raise SourceError(f"{spec_s}: the pattern matches no files")
        files = [f for f in matches if f.suffix.lower() in IMAGE_EXTENSIONS]
        if not files:
            raise SourceError(f"{spec_s}: the pattern matches {len(matches)} files but no images (expected files "
                              "ending in .jpg, .png, .bmp, .tif, ...)")
    elif Path(spec_s).is_file() and Path(spec_s).suffix.lower() in IMAGE_EXTENSIONS:
        files = [Path(spec_s)]  # a single image: a one-frame sequence
    else:
        folder = Path(spec_s)
        if not folder.is_dir():
            raise SourceError(f"{folder}: no such folder")
        try:
            files = [f for f in folder.iterdir() if f.is_file() and f.suffix.lower() in IMAGE_EXTENSIONS]
        except OSError as exc:
            raise SourceError(f"{folder}: cannot list the folder ({exc.strerror})") from None
        if not files:
            raise SourceError(f"{folder}: no images in the folder (expected files ending in "
                              ".jpg, .png, .bmp, .tif, ...)")
    return sorted(files, key=lambda f: natural_key(str(f)))


class ImageFolderSource(FrameSource):
    """Frames read from a naturally sorted list of image files (never dropped)."""

    def __init__(self, spec: str | Path, *, queue_size: int = 8, fps: float | None = None,
                 name: str | None = None) -> None:
        super().__init__(queue_size)
        self.files = list_images(spec)
        spec_s = str(spec)
        self.name = name or (Path(spec_s).name if not is_glob(spec_s) else Path(spec_s).parent.name or spec_s)
        if fps is not None and not fps > 0:
            raise SourceError(f"{spec_s}: fps: expected a positive frame rate, got {fps}")
        self.fps = float(fps) if fps is not None else None
        self.frame_count = len(self.files)
        self._pending: np.ndarray | None = self._load(self.files[0])
        self.size = (int(self._pending.shape[1]), int(self._pending.shape[0]))
        self._start()

    @staticmethod
    def _load(path: Path) -> np.ndarray:
        import cv2

        image = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if image is None:
            raise SourceError(f"{path}: cannot read the image (unreadable, corrupt or not an image)")
        if image.dtype != np.uint8:  # IMREAD_COLOR already gives 8 bits for 16-bit files; float HDR/EXR not
            image = cv2.convertScaleAbs(image, alpha=255.0 if image.dtype.kind == "f" else 1.0)
        return image

    def _next(self) -> tuple[np.ndarray, float] | None:
        i = self._index
        if i >= len(self.files):
            return None
        if self._pending is not None:
            image, self._pending = self._pending, None
        else:
            image = self._load(self.files[i])
            if (image.shape[1], image.shape[0]) != self.size:
                w, h = self.size
                raise SourceError(f"{self.files[i]}: image is {image.shape[1]}x{image.shape[0]} px, expected "
                                  f"{w}x{h} like the first image of the sequence")
        return image, i / (self.fps or 1.0)
