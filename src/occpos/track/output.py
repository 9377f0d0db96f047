"""positions.csv + positions.jsonl: the tracker's rows, written and flushed frame by frame.

CSV columns (contract, in this order; extra columns after)::

    frame,time,track_id,x,y,z,cov_xx,cov_xy,cov_yy,vx,vy,speed,heading,state,height,height_known,n_used,
    predicted,method

Units: time s; x, y, z, height m; cov m^2; vx, vy, speed m/s; heading rad (atan2(vy, vx), world axes).
The JSONL file holds the same records, one JSON object per row with the same keys; a writer made with
``times=True`` (``occpos track``) adds ``capture_time`` (wall clock s, epoch, the frame's capture: a live
source's receive time, a file's read time; null where unknown) and ``output_time`` (wall clock s when the row was
written) to each JSONL record (the CSV is unchanged). Every :meth:`write` ends with a flush, so an interrupted run
leaves only complete lines.
"""

from __future__ import annotations

import csv
import json
import math
import time
from pathlib import Path
from typing import IO, Any

from occpos import csvio
from occpos.track.tracker import TrackOutput

COLUMNS = ("frame", "time", "track_id", "x", "y", "z", "cov_xx", "cov_xy", "cov_yy", "vx", "vy", "speed",
           "heading", "state", "height", "height_known", "n_used", "predicted", "method")


def _f(v: float, nd: int) -> float | None:
    return round(float(v), nd) if math.isfinite(v) else None


def row_record(r: TrackOutput, extra_columns: tuple[str, ...] = ()) -> dict[str, Any]:
    """A row as an ordered dict of the CSV columns (floats rounded: 0.1 mm, 1e-8 m^2, 1 us)."""
    rec: dict[str, Any] = {
        "frame": int(r.frame), "time": _f(r.time, 6), "track_id": int(r.track_id),
        "x": _f(r.x, 4), "y": _f(r.y, 4), "z": _f(r.z, 4),
        "cov_xx": _f(r.cov[0, 0], 8), "cov_xy": _f(r.cov[0, 1], 8), "cov_yy": _f(r.cov[1, 1], 8),
        "vx": _f(r.vx, 4), "vy": _f(r.vy, 4), "speed": _f(r.speed, 4), "heading": _f(r.heading, 4),
        "state": r.state, "height": _f(r.height, 4), "height_known": bool(r.height_known),
        "n_used": int(r.n_used), "predicted": bool(r.predicted), "method": r.method,
    }
    for c in extra_columns:
        rec[c] = getattr(r, c)
    return rec


class PositionsWriter:
    """``with PositionsWriter(outdir) as w: w.write(rows)`` -> OUTDIR/<stem>.csv and OUTDIR/<stem>.jsonl.

    ``extra_columns`` name further :class:`TrackOutput` fields (e.g. 'cameras' for fusion), appended after the
    contract columns; ``stem`` is 'positions' (online) or e.g. 'positions_smoothed'.
    """

    def __init__(self, outdir: str | Path, extra_columns: tuple[str, ...] = (), stem: str = "positions",
                 times: bool = False) -> None:
        self.outdir = Path(outdir)
        self.times = bool(times)
        self.outdir.mkdir(parents=True, exist_ok=True)
        self.extra_columns = tuple(extra_columns)
        self.csv_path = self.outdir / f"{stem}.csv"
        self.jsonl_path = self.outdir / f"{stem}.jsonl"
        self._csv_fh: IO[str] = open(self.csv_path, "w", newline="", encoding="utf-8")  # noqa: SIM115
        self._jsonl_fh: IO[str] = open(self.jsonl_path, "w", encoding="utf-8")  # noqa: SIM115
        self._csv = csv.writer(self._csv_fh, lineterminator="\n")
        self._csv.writerow(COLUMNS + self.extra_columns)
        self._csv_fh.flush()
        self.rows = 0

    def write(self, rows: list[TrackOutput], capture_time: float | None = None) -> float:
        """Append one frame's rows to both files and flush; returns the output time (wall clock s, epoch, taken
        just before writing), which the JSONL records carry as ``output_time`` when ``times`` is set."""
        output_time = time.time()
        stamp = {"capture_time": None if capture_time is None else _f(capture_time, 6),
                 "output_time": round(output_time, 6)}
        for r in rows:
            rec = row_record(r, self.extra_columns)
            self._csv.writerow(["" if v is None else (str(v).lower() if isinstance(v, bool) else v)
                                for v in rec.values()])
            if self.times:
                rec.update(stamp)
            self._jsonl_fh.write(json.dumps(rec, separators=(",", ":")) + "\n")
        self.rows += len(rows)
        self._csv_fh.flush()
        self._jsonl_fh.flush()
        return output_time

    def close(self) -> None:
        for fh in (self._csv_fh, self._jsonl_fh):
            if not fh.closed:
                fh.close()

    def __enter__(self) -> PositionsWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def read_positions(path: str | Path) -> list[dict]:
    """Rows of a positions.csv as dicts (ints, floats, bools typed; extra columns as text), by
    :func:`occpos.csvio.read_positions` (the project's one positions reader).

    Only ``frame,time,track_id,x,y`` are required, so any trajectory CSV with those columns can be read.
    """
    return csvio.read_positions(path)
