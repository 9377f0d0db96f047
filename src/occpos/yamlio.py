"""Reading user YAML files with one-line errors (file, line, problem) instead of tracebacks."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from occpos.errors import InputError


def read_yaml(path: str | Path, what: str = "file") -> Any:
    """Parse a YAML file; an unreadable file or invalid YAML raises :class:`InputError` naming the file, the
    line where the parser stopped, and ``what`` the file was supposed to be (e.g. 'config file')."""
    import yaml

    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"{path}: {what} not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        raise InputError(f"{path}: cannot read {what} ({reason})") from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = f":{mark.line + 1}" if mark is not None else ""
        raise InputError(f"{path}{line}: not valid YAML ({getattr(exc, 'problem', None) or exc})") from None
