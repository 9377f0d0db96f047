"""The capture machinery: queue policies (never drop / drop oldest), errors after frames, prompt close."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from occpos.errors import EXIT_SOURCE, SourceError
from occpos.sources.base import Frame, FrameSource, _FrameQueue


class CountingSource(FrameSource):
    """Synthetic source: ``n`` frames (image value = index mod 256), optional delay, optional error at the end."""

    def __init__(self, n: int, live: bool = False, queue_size: int = 4, delay: float = 0.0,
                 error: Exception | None = None) -> None:
        super().__init__(queue_size)
        self.name, self.size, self.live, self.n, self.delay, self.error = "count", (8, 6), live, n, delay, error
        self.released = threading.Event()
        self._start()

    def _next(self):
        if self._index >= self.n:
            if self.error is not None:
                raise self.error
            return None
        if self.delay:
            time.sleep(self.delay)
        return np.full((6, 8, 3), self._index % 256, np.uint8), self._index * 0.1

    def _release(self):
        self.released.set()


def test_offline_source_delivers_every_frame_to_a_slow_consumer():
    src = CountingSource(30, live=False, queue_size=2)
    got = []
    for f in src:
        got.append(f)
        time.sleep(0.002)  # slower than the producer: it must block, not drop
    assert [f.index for f in got] == list(range(30))
    assert all(int(f.image[0, 0, 0]) == f.index for f in got)
    assert [f.time for f in got] == pytest.approx([0.1 * i for i in range(30)])
    assert src.stats.read == src.stats.delivered == 30 and src.stats.dropped == 0
    assert src.released.wait(2)


def test_live_source_drops_the_oldest_frames_and_counts_them():
    src = CountingSource(50, live=True, queue_size=3)
    src._thread.join(5)  # let the producer run to the end before consuming anything
    got = [f.index for f in src]
    assert got == [47, 48, 49]  # the freshest queue_size frames survive
    assert src.stats.dropped == 47 and src.stats.read == 50 and src.stats.delivered == 3


def test_error_is_raised_after_the_frames_before_it():
    src = CountingSource(5, error=SourceError("count: stream gone"))
    got = []
    with pytest.raises(SourceError, match="stream gone"):
        for f in src:
            got.append(f.index)
    assert got == [0, 1, 2, 3, 4]
    assert SourceError("x").exit_code == EXIT_SOURCE == 4


def test_unexpected_exception_in_thread_becomes_a_source_error():
    src = CountingSource(2, error=ZeroDivisionError("boom"))
    with pytest.raises(SourceError, match="capture failed: ZeroDivisionError: boom"):
        list(src)


def test_close_stops_a_blocked_producer_promptly():
    src = CountingSource(10_000, live=False, queue_size=2)
    it = iter(src)
    assert next(it).index == 0
    t0 = time.monotonic()
    src.close()
    assert time.monotonic() - t0 < 1.0
    assert not src._thread.is_alive()
    assert src.released.is_set()
    assert list(it) == []  # a closed source yields nothing more and raises nothing


def test_context_manager_closes_and_source_iterates_once():
    with CountingSource(100, delay=0.001) as src:
        for f in src:
            if f.index == 3:
                break
    assert src.released.wait(2)
    with pytest.raises(SourceError, match="only once"):
        iter(src)


def test_queue_size_must_be_positive():
    with pytest.raises(SourceError, match="queue_size"):
        CountingSource(1, queue_size=0)


def test_frame_queue_blocking_put_waits_for_space():
    q = _FrameQueue(1)
    f0, f1 = (Frame(i, 0.0, np.zeros((1, 1, 3), np.uint8), "q") for i in range(2))
    assert q.put(f0, drop_oldest=False) == (True, 0)
    done = threading.Event()

    def put_second():
        q.put(f1, drop_oldest=False)
        done.set()

    threading.Thread(target=put_second, daemon=True).start()
    assert not done.wait(0.3)  # full: blocked
    assert q.get() is f0
    assert done.wait(2)
    assert q.get() is f1
    q.finish()
    assert q.get() is None
