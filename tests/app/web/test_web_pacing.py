"""occpos.app.pacing: frames yielded at their times (never earlier), late frames not dropped nor waited for."""

from __future__ import annotations

import math
import time

from occpos.app.pacing import paced


class FakeClock:
    def __init__(self) -> None:
        self.now = 100.0
        self.sleeps: list[float] = []

    def __call__(self) -> float:
        return self.now

    def sleep(self, s: float) -> None:
        self.sleeps.append(s)
        self.now += s


def test_sleeps_to_frame_time_minus_elapsed():
    clock = FakeClock()
    out = []
    for t in paced([5.0, 5.1, 5.3, 5.3, 6.0], lambda t: t, clock=clock, sleep=clock.sleep):
        out.append((t, clock.now))
        clock.now += 0.05  # the job works 50 ms per frame
    assert [t for t, _ in out] == [5.0, 5.1, 5.3, 5.3, 6.0]
    # each frame leaves at start + (t - t0): the 50 ms of work are taken off the wait, not added to it
    assert [round(now - 100.0, 9) for _, now in out] == [0.0, 0.1, 0.3, 0.35, 1.0]
    assert [round(s, 9) for s in clock.sleeps] == [0.05, 0.15, 0.6]


def test_late_frames_are_yielded_at_once_and_not_dropped():
    clock = FakeClock()
    out = []
    for t in paced([0.0, 0.1, 0.2, 0.3, 1.0], lambda t: t, clock=clock, sleep=clock.sleep):
        out.append(t)
        if t == 0.0:
            clock.now += 0.5  # a slow frame: the next three are late
    assert out == [0.0, 0.1, 0.2, 0.3, 1.0]
    assert [round(s, 9) for s in clock.sleeps] == [0.5]  # only the last one, due at +1.0 s, was waited for


def test_nonfinite_and_backward_times_are_not_waited_for():
    clock = FakeClock()
    items = [0.0, float("nan"), -3.0, 0.2]
    out = list(paced(items, lambda t: t, clock=clock, sleep=clock.sleep))
    assert len(out) == 4 and math.isnan(out[1]) and out[2] == -3.0 and out[3] == 0.2
    assert [round(s, 9) for s in clock.sleeps] == [0.2]


def test_real_clock_is_never_faster_than_the_times():
    times = [0.0, 0.02, 0.04, 0.06, 0.08, 0.10]
    t0 = time.monotonic()
    stamps = [time.monotonic() - t0 for _ in paced(times, lambda t: t)]
    assert all(s >= t - 1e-6 for s, t in zip(stamps, times, strict=True))
