"""The one reader of the project's small hand-written CSV files (landmarks, points, truth, visits): lines with
their numbers, so every error can name file and line."""

from __future__ import annotations

import csv
from pathlib import Path

from occpos.errors import InputError


def read_csv_lines(path: str | Path) -> list[tuple[int, list[str], str]]:
    """UTF-8 CSV (a BOM allowed) -> (1-based line number, cells stripped of spaces, the line stripped) for every
    line that is not blank and not a ``#`` comment, header included; InputError naming the file when it is missing
    or unreadable."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: file not found")
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read as UTF-8 text ({exc})") from None
    return [(n, [c.strip() for c in next(csv.reader([ln]))], ln.strip())
            for n, ln in enumerate(text.splitlines(), start=1) if ln.strip() and not ln.lstrip().startswith("#")]
