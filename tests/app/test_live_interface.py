"""occpos.app.live: latency percentiles and the live sink of ``occpos track``."""

from __future__ import annotations

import numpy as np
import pytest

from occpos.app.live import LatencyRecorder, LiveFrame, LiveSink


def test_latency_percentiles_in_ms_and_nonfinite_ignored():
    rec = LatencyRecorder()
    assert rec.summary_ms() is None and rec.quantile_s(0.99) is None
    for v in np.linspace(0.001, 0.100, 100):
        rec.add(float(v))
    rec.add(float("nan"))
    rec.add(float("inf"))
    s = rec.summary_ms()
    assert rec.count == 100
    assert s["max"] == pytest.approx(100.0)
    assert s["p50"] == pytest.approx(50.5, abs=0.01)
    assert s["p99"] == pytest.approx(99.01, abs=0.01)
    assert rec.quantile_s(0.5) == pytest.approx(0.0505)


def test_latency_window_keeps_the_newest():
    rec = LatencyRecorder(window=10)
    for v in [1.0] * 10 + [0.01] * 10:
        rec.add(v)
    assert rec.summary_ms()["max"] == pytest.approx(10.0)


class _Recorder:
    def __init__(self, fail: bool = False) -> None:
        self.frames: list[LiveFrame] = []
        self.closed = False
        self.fail = fail

    def update(self, frame: LiveFrame) -> None:
        self.frames.append(frame)

    def close(self) -> None:
        self.closed = True
        if self.fail:
            raise RuntimeError("close failed")


def test_live_sink_closes_every_consumer_even_when_one_fails():
    a, b = _Recorder(fail=True), _Recorder()
    sink = LiveSink([a, b])
    with pytest.raises(RuntimeError):
        sink.close()
    assert a.closed and b.closed
