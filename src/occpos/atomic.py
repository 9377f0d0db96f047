"""Whole-file writes via a temporary file in the same folder + rename: an interrupted run never leaves half a
file, and a reader sees the old or the new file, nothing between."""

from __future__ import annotations

import os
import secrets
from pathlib import Path


def write_bytes_atomic(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` (parent folders created) atomically; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # a unique temporary name (concurrent writers never share one); os.open with 0o666 keeps the umask's file mode
    # (tempfile.mkstemp would make every output owner-only, 0600)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def write_text_atomic(path: str | Path, text: str) -> Path:
    """UTF-8 ``text`` to ``path`` atomically (:func:`write_bytes_atomic`); returns the path."""
    return write_bytes_atomic(path, text.encode("utf-8"))
