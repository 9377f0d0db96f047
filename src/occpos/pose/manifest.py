"""The bundled model file, its manifest (sha256, exporter versions, licence) and file hashing."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

DATA_DIR = Path(__file__).resolve().parents[1] / "data"
DEFAULT_MODEL = "yolo11n-pose.onnx"  # exported by scripts/export_pose_model.py


def default_model_path() -> Path:
    """The bundled ONNX pose model in ``occpos/data/`` (Ultralytics YOLO11n-pose, AGPL-3.0)."""
    return DATA_DIR / DEFAULT_MODEL


def resolve_model_path(model: str | Path | None) -> Path:
    """A model file path, or the name of a bundled model ('yolo11n-pose', 'yolo11n-pose-int8') -> its path.

    None or '' gives the default bundled model. A bare name (no folder, no .onnx) that names a bundled file
    resolves to it; anything else is taken as a path as given.
    """
    if model is None or str(model) == "":
        return default_model_path()
    p = Path(model)
    if p.suffix != ".onnx" and p.parent == Path(".") and not p.exists():
        bundled = DATA_DIR / f"{p.name}.onnx"
        if bundled.is_file():
            return bundled
    return p


def bundled_models() -> list[str]:
    """Names of the ONNX models shipped in ``occpos/data/``."""
    return sorted(p.stem for p in DATA_DIR.glob("*.onnx"))


def sha256_file(path: str | Path) -> str:
    """Hex sha256 of a file, read in 1 MiB chunks."""
    h = hashlib.sha256()
    with Path(path).open("rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def read_manifest(model_path: str | Path) -> dict | None:
    """The manifest JSON beside a model (``X.onnx`` -> ``X.json``), or None when there is none or it is unreadable."""
    p = Path(model_path).with_suffix(".json")
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None
