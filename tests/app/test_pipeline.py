"""Overlapped stages (occpos.app.pipeline) and the latency fields of ``occpos track`` from a source."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import threading
import time

import pytest

from occpos.app.pipeline import StageThread, ThreadedSink
from occpos.app.sinks import LatencyTrend, SinkBase
from occpos.cli import main
from occpos.errors import InputError
from occpos.track.output import read_positions
from testkit import REPO

PETS_CAMERA = REPO / "calib" / "pets2009_view001.yaml"


def test_stage_thread_keeps_order_and_runs_in_another_thread():
    seen: list[str] = []

    def slow_square(x: int) -> int:
        seen.append(threading.current_thread().name)
        time.sleep(0.001 * (x % 3))  # uneven work: order must still hold
        return x * x

    with StageThread(range(50), slow_square, maxsize=2, name="w") as st:
        assert list(st) == [x * x for x in range(50)]
    assert set(seen) == {"w"}


def test_stage_thread_is_bounded_and_blocks_instead_of_dropping():
    produced: list[int] = []

    def items():
        for i in range(100):
            produced.append(i)
            yield i

    st = StageThread(items(), lambda x: x, maxsize=3)
    it = iter(st)
    assert next(it) == 0
    time.sleep(0.3)  # the worker runs ahead only as far as the queue allows
    assert len(produced) <= 1 + 3 + 1
    assert list(it) == list(range(1, 100))  # nothing dropped
    st.close()


def test_an_error_in_the_stage_comes_after_the_results_before_it():
    def fn(x: int) -> int:
        if x == 5:
            raise InputError("frame 5: bad")
        return x

    got = []
    with StageThread(range(10), fn) as st, pytest.raises(InputError, match="frame 5"):
        for v in st:
            got.append(v)
    assert got == [0, 1, 2, 3, 4]


def test_close_stops_a_worker_blocked_on_a_full_queue():
    st = StageThread(iter(range(10**9)), lambda x: x, maxsize=1, name="blocked")
    assert next(iter(st)) == 0
    t0 = time.monotonic()
    st.close(timeout=5)
    assert time.monotonic() - t0 < 2 and not st._thread.is_alive()


class _Recorder(SinkBase):
    stage = "rec"

    def __init__(self, fail_at: int | None = None) -> None:
        self.frames: list[int] = []
        self.closed = False
        self.fail_at = fail_at

    def write(self, frame) -> None:
        if frame == self.fail_at:
            raise OSError("disk full")
        time.sleep(0.002)
        self.frames.append(frame)

    def close(self) -> None:
        self.closed = True


def test_threaded_sink_writes_every_frame_in_order_before_closing():
    inner = _Recorder()
    with ThreadedSink(inner, maxsize=2) as ts:
        for i in range(30):
            ts.write(i)  # type: ignore[arg-type]  # any object stands for a JobFrame here
    assert inner.frames == list(range(30)) and inner.closed


def test_threaded_sink_raises_the_inner_error_and_still_closes():
    inner = _Recorder(fail_at=3)
    ts = ThreadedSink(inner)
    with pytest.raises(OSError, match="disk full"):
        for i in range(6):
            ts.write(i)  # type: ignore[arg-type]
        ts.close()
    ts.close()
    assert inner.closed and inner.frames == [0, 1, 2]


def test_latency_trend_blocks_and_stays_bounded():
    tr = LatencyTrend(block=2, max_blocks=4)
    for v in [0.1, 0.1, 0.2, 0.2, 0.3, 0.3, 0.4, 0.4, 0.5]:
        tr.add(v)
    s = tr.summary_ms()
    assert s is not None and s["frames_per_block"] == 4  # 4 blocks reached -> merged pairwise
    assert s["p50"] == pytest.approx([150.0, 350.0, 500.0])


def _track(video, out, *extra):
    return main(["track", str(video), "--camera", str(PETS_CAMERA), "-o", str(out), "-q", "--fps", "7",
                 "--no-map", *extra])


def test_overlapped_track_equals_the_sequential_one_and_records_latency(tmp_path, shared_data):
    video = shared_data("pets2009-s2l1", "video", "vtest.avi")
    off = tmp_path / "config.yaml"
    off.write_text("pose:\n  overlap: false\n")
    assert _track(video, tmp_path / "seq", "--max-frames", "6", "--config", str(off)) == 0
    t0 = time.time()
    assert _track(video, tmp_path / "par", "--max-frames", "6") == 0
    seq, par = ((tmp_path / d / "positions.csv").read_text() for d in ("seq", "par"))
    assert par == seq and par.count("\n") > 3
    s = json.loads((tmp_path / "par" / "summary.json").read_text())
    assert s["overlap"] is True and s["frames"]["processed"] == 6
    lat = s["latency_ms"]
    assert set(lat) == {"p50", "p95", "p99", "max"} and 0 < lat["p50"] <= lat["p95"] <= lat["p99"] <= lat["max"]
    assert s["latency_trend_ms"]["frames_per_block"] == 50 and len(s["latency_trend_ms"]["p50"]) == 1
    rows = [json.loads(line) for line in (tmp_path / "par" / "positions.jsonl").read_text().splitlines()]
    for r in rows:  # wall clocks of this run; a row is written after its frame was read
        assert t0 < r["capture_time"] < r["output_time"] < time.time()
        assert 1e3 * (r["output_time"] - r["capture_time"]) <= lat["max"] + 1e-3
    assert "capture_time" not in (tmp_path / "par" / "positions.csv").read_text().splitlines()[0]


def test_sigint_during_an_overlapped_video_run_keeps_every_output_whole(tmp_path, shared_data):
    """Ctrl-C while the pose thread and the video thread run: exit 130, summary.json's last frame is the last
    row's, and annotated.avi holds exactly the frames processed."""
    import cv2

    video = shared_data("pets2009-s2l1", "video", "vtest.avi")
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-c", "from occpos.cli import main; main()", "track", str(video),
                             "-c", str(PETS_CAMERA), "-o", str(out), "-q", "--video", "--no-map"],
                            stderr=subprocess.PIPE)
    csv_path = out / "positions.csv"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not (csv_path.exists() and csv_path.read_text().count("\n") > 6):
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err.decode()
    assert "Traceback" not in err.decode()
    s = json.loads((out / "summary.json").read_text())
    assert s["interrupted"] is True and s["overlap"] is True
    assert s["frames"]["last"] == max(r["frame"] for r in read_positions(csv_path))
    assert int(cv2.VideoCapture(str(out / "annotated.avi")).get(cv2.CAP_PROP_FRAME_COUNT)) == \
        s["frames"]["processed"]
