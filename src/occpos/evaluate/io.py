"""CSV inputs of ``occpos evaluate``: positions, truth, landmarks, visits. Errors name file, row and column.

Row numbers are file line numbers (the header is line 1). Extra columns are ignored; column order is free.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

import numpy as np

from occpos.errors import InputError

_TRUE = {"true", "1", "yes", "y", "t"}
_FALSE = {"false", "0", "no", "n", "f", ""}


def _parse(value: str, kind: str, where: str) -> Any:
    v = value.strip()
    if kind == "str":
        if not v:
            raise InputError(f"{where}: expected a value, got an empty cell")
        return v
    if kind == "bool":
        lv = v.lower()
        if lv in _TRUE:
            return True
        if lv in _FALSE:
            return False
        raise InputError(f"{where}: expected true/false, got {value!r}")
    if kind == "int":
        try:
            f = float(v)
        except ValueError:
            raise InputError(f"{where}: expected an integer, got {value!r}") from None
        if not math.isfinite(f) or f != int(f):
            raise InputError(f"{where}: expected an integer, got {value!r}")
        return int(f)
    try:
        f = float(v)
    except ValueError:
        raise InputError(f"{where}: expected a number, got {value!r}") from None
    if not math.isfinite(f):
        raise InputError(f"{where}: expected a finite number, got {value!r}")
    return f


def read_table(path: str | Path, required: dict[str, str], optional: dict[str, str] | None = None,
               what: str = "CSV", alternatives: list[dict[str, str]] | None = None) -> dict[str, np.ndarray]:
    """Read a CSV with a header into column arrays.

    ``required`` / ``optional`` map column name -> kind ('int', 'float', 'bool', 'str'). ``alternatives``: other
    accepted required sets (the first fully present one is used). Returns name -> (N,) array.
    """
    path = Path(path)
    optional = optional or {}
    try:
        fh = path.open("r", encoding="utf-8", newline="")
    except OSError as exc:
        raise InputError(f"{path}: cannot read {what} ({exc.strerror})") from None
    with fh:
        reader = csv.reader(fh)
        try:
            header = next(reader)
        except StopIteration:
            raise InputError(f"{path}: empty file; expected a header line with "
                             f"{','.join(required)}") from None
        except csv.Error as exc:
            raise InputError(f"{path}:1: not valid CSV ({exc})") from None
        header = [h.strip() for h in header]
        sets = [required] + list(alternatives or [])
        chosen = next((s for s in sets if all(c in header for c in s)), None)
        if chosen is None:
            missing = [c for c in required if c not in header]
            raise InputError(f"{path}:1: missing column(s) {', '.join(missing)} (header: {','.join(header)}; "
                             f"expected {' or '.join(','.join(s) for s in sets)})")
        cols = {**chosen, **{k: v for k, v in optional.items() if k in header}}
        idx = {c: header.index(c) for c in cols}
        data: dict[str, list] = {c: [] for c in cols}
        lineno = 1
        try:
            for lineno, row in enumerate(reader, start=2):
                if not row or all(not c.strip() for c in row):
                    continue
                if len(row) < len(header):
                    raise InputError(f"{path}:{lineno}: expected {len(header)} columns, got {len(row)}")
                for c, kind in cols.items():
                    data[c].append(_parse(row[idx[c]], kind, f"{path}:{lineno}: column '{c}'"))
        except csv.Error as exc:
            raise InputError(f"{path}:{lineno}: not valid CSV ({exc})") from None
    out: dict[str, np.ndarray] = {}
    for c, kind in cols.items():
        dtype = {"int": np.int64, "float": np.float64, "bool": bool, "str": object}[kind]
        out[c] = np.array(data[c], dtype=dtype)
    return out


def read_positions_csv(path: str | Path) -> dict[str, np.ndarray]:
    """positions.csv (contract columns; uses frame, time, track_id, x, y and optional predicted)."""
    t = read_table(path, {"frame": "int", "time": "float", "track_id": "str", "x": "float", "y": "float"},
                   {"predicted": "bool"}, what="positions CSV")
    if "predicted" not in t:
        t["predicted"] = np.zeros(len(t["frame"]), bool)
    return t


def read_truth_csv(path: str | Path) -> dict[str, np.ndarray]:
    """truth.csv: frame, id, x, y (m) [, time]."""
    return read_table(path, {"frame": "int", "id": "str", "x": "float", "y": "float"}, {"time": "float"},
                      what="truth CSV")


def read_landmarks_csv(path: str | Path) -> dict[str, np.ndarray]:
    """landmarks.csv: id, x, y [, z] (m), read by :func:`occpos.camera.landmarks.read_landmarks` (the project's one
    landmark reader) -> id -> (2,) floor array."""
    from occpos.camera.landmarks import read_landmarks

    t = read_landmarks(path)
    return {lid: t.values[k, :2].copy() for k, lid in enumerate(t.ids)}


def read_visits_csv(path: str | Path, landmarks: dict[str, np.ndarray] | None = None) -> list[dict]:
    """visits.csv: landmark, start_frame, end_frame  or  landmark, start_time, end_time (s).

    Returns rows {landmark, start, end, unit ('frame' | 'time'), row}.
    """
    t = read_table(path, {"landmark": "str", "start_frame": "int", "end_frame": "int"}, what="visits CSV",
                   alternatives=[{"landmark": "str", "start_time": "float", "end_time": "float"}])
    unit = "frame" if "start_frame" in t else "time"
    s, e = (t["start_frame"], t["end_frame"]) if unit == "frame" else (t["start_time"], t["end_time"])
    rows = []
    for i in range(len(t["landmark"])):
        col = "end_frame" if unit == "frame" else "end_time"
        if e[i] < s[i]:
            raise InputError(f"{path}:{i + 2}: column '{col}': end {e[i]} is before start {s[i]}")
        lid = t["landmark"][i]
        if landmarks is not None and lid not in landmarks:
            raise InputError(f"{path}:{i + 2}: column 'landmark': unknown landmark {lid!r} "
                             f"(landmarks file has {', '.join(landmarks)})")
        rows.append({"landmark": lid, "start": s[i].item(), "end": e[i].item(), "unit": unit, "row": i + 2})
    if not rows:
        raise InputError(f"{path}: no visits")
    return rows


def positions_from_rows(rows: Any) -> dict[str, np.ndarray]:
    """Column arrays from a list of dicts (e.g. track.output.read_positions) or a column dict."""
    if isinstance(rows, dict):
        t = {k: np.asarray(v) for k, v in rows.items()}
    else:
        rows = list(rows)
        keys = ("frame", "time", "track_id", "x", "y", "predicted")
        t = {k: np.array([r.get(k, False if k == "predicted" else (0.0 if k == "time" else None))
                          for r in rows]) for k in keys}
    n = len(t["frame"])
    if "time" not in t:
        t["time"] = np.zeros(n)
    if "predicted" not in t:
        t["predicted"] = np.zeros(n, bool)
    pred = t["predicted"]
    if pred.dtype != bool:
        pred = np.array([str(v).strip().lower() in _TRUE for v in pred], bool)
    return {"frame": t["frame"].astype(np.int64), "time": t["time"].astype(float),
            "track_id": np.array([str(v) for v in t["track_id"]], object), "x": t["x"].astype(float),
            "y": t["y"].astype(float), "predicted": pred}


def truth_from_rows(rows: Any) -> dict[str, np.ndarray]:
    """Column arrays (frame, id, x, y[, time]) from a list of dicts or a column dict."""
    if isinstance(rows, dict):
        t = {k: np.asarray(v) for k, v in rows.items()}
    else:
        rows = list(rows)
        t = {k: np.array([r[k] for r in rows]) for k in ("frame", "id", "x", "y")}
        if rows and "time" in rows[0]:
            t["time"] = np.array([r["time"] for r in rows], float)
    out = {"frame": t["frame"].astype(np.int64), "id": np.array([str(v) for v in t["id"]], object),
           "x": t["x"].astype(float), "y": t["y"].astype(float)}
    if "time" in t:
        out["time"] = t["time"].astype(float)
    return out
