"""positions.csv / positions.jsonl writer and reader."""

from __future__ import annotations

import json

import numpy as np
import pytest

from occpos.errors import InputError
from occpos.track.output import COLUMNS, PositionsWriter, read_positions
from occpos.track.tracker import TrackOutput


def row(frame, tid, x, cameras=""):
    return TrackOutput(frame=frame, time=frame * 0.04, track_id=tid, x=x, y=2.5, z=0.0,
                       cov=np.array([[0.01, 0.002], [0.002, 0.02]]), vx=0.5, vy=0.0, speed=0.5, heading=0.0,
                       state="moving", height=1.8, height_known=frame > 0, n_used=11, predicted=frame == 2,
                       method="wmean", cameras=cameras)


def test_columns_flush_and_roundtrip(tmp_path):
    with PositionsWriter(tmp_path, extra_columns=("cameras",)) as w:
        w.write([row(0, 1, 1.0, "c1;c2"), row(0, 2, 3.0)])
        # flushed per frame: readable while the writer is open
        lines = (tmp_path / "positions.csv").read_text().splitlines()
        assert lines[0] == ",".join(COLUMNS) + ",cameras" and len(lines) == 3
        w.write([row(2, 1, 1.1)])
    rows = read_positions(tmp_path / "positions.csv")
    assert [r["frame"] for r in rows] == [0, 0, 2]
    assert rows[0]["x"] == 1.0 and rows[0]["cov_xy"] == 0.002 and rows[0]["cameras"] == "c1;c2"
    assert rows[2]["predicted"] is True and rows[0]["height_known"] is False
    js = [json.loads(s) for s in (tmp_path / "positions.jsonl").read_text().splitlines()]
    assert len(js) == 3
    for a, b in zip(js, rows, strict=True):
        for k in COLUMNS:
            assert a[k] == b[k]


def test_read_positions_errors(tmp_path):
    p = tmp_path / "bad.csv"
    p.write_text("frame,time,x,y\n0,0,1,1\n")
    with pytest.raises(InputError, match="track_id"):
        read_positions(p)
    p.write_text("frame,time,track_id,x,y\n0,0,1,one,1\n")
    with pytest.raises(InputError, match=r"bad.csv:2: x"):
        read_positions(p)
    with pytest.raises(InputError, match="cannot read"):
        read_positions(tmp_path / "missing.csv")


def test_jsonl_rows_carry_capture_and_output_times_when_asked(tmp_path):
    """``times=True`` (occpos track): every JSONL row gets its frame's capture_time and the output_time
    returned by write (wall clock s); the CSV keeps the contract columns; without a capture time it is null."""
    import time

    t0 = time.time()
    with PositionsWriter(tmp_path, times=True) as w:
        out_t = w.write([row(0, 1, 1.0), row(0, 2, 3.0)], capture_time=t0 - 0.25)
        w.write([row(1, 1, 1.1)])
    recs = [json.loads(line) for line in (tmp_path / "positions.jsonl").read_text().splitlines()]
    assert [r["capture_time"] for r in recs] == [round(t0 - 0.25, 6)] * 2 + [None]
    assert recs[0]["output_time"] == recs[1]["output_time"] == round(out_t, 6) and t0 <= out_t <= time.time()
    assert recs[2]["output_time"] >= out_t
    assert (tmp_path / "positions.csv").read_text().splitlines()[0] == ",".join(COLUMNS)
    with PositionsWriter(tmp_path / "plain") as w:  # the default (fuse, smoothed): no time fields
        w.write([row(0, 1, 1.0)], capture_time=t0)
    assert "capture_time" not in (tmp_path / "plain" / "positions.jsonl").read_text()
