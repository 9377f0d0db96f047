"""Landmark and clicked-point CSV files.

``LANDMARKS.csv``: ``id,x,y[,z]`` world metres (z defaults to 0, the floor). ``POINTS.csv``: ``id,u,v`` pixels of
the original (distorted) image, OpenCV convention (pixel centres at integers). Both: a header row naming the
columns, ``#`` comment lines and blank lines allowed, ids are strings (``21`` and ``021`` differ).
Every problem raises :class:`InputError` naming the file and line.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from occpos.atomic import write_text_atomic
from occpos.csvio import read_csv_lines
from occpos.errors import InputError


@dataclass
class Table:
    """Rows of one CSV file: ``ids`` (N,), ``values`` (N, k) float, ``lines`` (N,) 1-based line numbers."""

    path: Path
    ids: list[str]
    values: np.ndarray
    lines: list[int]

    def index(self) -> dict[str, int]:
        return {i: k for k, i in enumerate(self.ids)}


def _read_table(path: str | Path, required: tuple[str, ...], optional: tuple[str, ...] = (),
                defaults: tuple[float, ...] = (), id_aliases: tuple[str, ...] = ()) -> Table:
    """``id_aliases``: other accepted names of the first (id) column, e.g. ``name``."""
    path = Path(path)
    lines_read = read_csv_lines(path)
    cols = ("id", *required, *optional)
    expect = ",".join(("id", *required)) + "".join(f"[,{c}]" for c in optional)
    header: list[str] | None = None
    ids: list[str] = []
    vals: list[list[float]] = []
    lines: list[int] = []
    seen: dict[str, int] = {}
    for lineno, row, line in lines_read:
        if header is None:
            header = [c.lower() for c in row]
            if header and header[0] in id_aliases:
                header[0] = "id"
            if header[: len(cols) - len(optional)] != list(cols[: len(cols) - len(optional)]) or \
                    any(h not in cols for h in header) or len(set(header)) != len(header):
                raise InputError(f"{path}:{lineno}: header must be '{expect}', got '{line}'")
            continue
        if len(row) != len(header):
            raise InputError(f"{path}:{lineno}: expected {len(header)} columns ({','.join(header)}), "
                             f"got {len(row)}")
        rid = row[0]
        if not rid:
            raise InputError(f"{path}:{lineno}: empty id")
        if rid in seen:
            raise InputError(f"{path}:{lineno}: duplicate id '{rid}' (first on line {seen[rid]})")
        rec = dict(zip(header, row, strict=True))
        nums: list[float] = []
        for c, d in zip((*required, *optional), (*(None,) * len(required), *defaults), strict=True):
            if c not in rec:
                nums.append(float(d))
                continue
            try:
                v = float(rec[c])
            except ValueError:
                raise InputError(f"{path}:{lineno}: {c}: expected a number, got '{rec[c]}'") from None
            if not np.isfinite(v):
                raise InputError(f"{path}:{lineno}: {c}: expected a finite number, got '{rec[c]}'")
            nums.append(v)
        seen[rid] = lineno
        ids.append(rid)
        vals.append(nums)
        lines.append(lineno)
    if header is None:
        raise InputError(f"{path}: empty file (expected header '{expect}' and rows)")
    if not ids:
        raise InputError(f"{path}: no rows after the header '{expect}'")
    k = len(required) + len(optional)
    return Table(path, ids, np.asarray(vals, float).reshape(-1, k), lines)


def read_landmarks(path: str | Path) -> Table:
    """``id,x,y[,z]`` in world metres -> Table with values (N, 3) (z = 0 where the column is absent).

    The one landmark format of the project (calibration, ``body fit``, ``evaluate``, the map of ``track``); the id
    column may also be headed ``name`` or ``landmark``.
    """
    return _read_table(path, ("x", "y"), ("z",), (0.0,), id_aliases=("name", "landmark"))


def read_points(path: str | Path) -> Table:
    """``id,u,v`` in original-image pixels -> Table with values (N, 2)."""
    return _read_table(path, ("u", "v"))


def write_points(path: str | Path, ids: list[str], uv: np.ndarray) -> None:
    """Write ``id,u,v`` (pixels, 3 decimals) atomically (temp + rename)."""
    rows = ["id,u,v"] + [f"{i},{u:.3f},{v:.3f}" for i, (u, v) in zip(ids, np.asarray(uv, float), strict=True)]
    write_text_atomic(path, "\n".join(rows) + "\n")
