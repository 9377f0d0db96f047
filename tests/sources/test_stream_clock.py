"""occpos.sources.stream_clock: a late frame keeps its capture time (stream time stamp), not its arrival."""

from __future__ import annotations

import math

import pytest

from occpos.sources.stream_clock import StreamClock


def _run(clock: StreamClock, frames: list[tuple[float, float]]) -> list[tuple[float, bool]]:
    return [clock.stamp(pts, wall) for pts, wall in frames]


def test_prompt_frames_keep_their_arrival_time():
    out = _run(StreamClock(), [(0.2 * k, 100.0 + 0.2 * k + 0.01 * (k % 3)) for k in range(20)])
    assert all(not late for _, late in out)
    assert all(abs(t - (100.0 + 0.2 * k)) < 0.03 for k, (t, _) in enumerate(out))


def test_frames_buffered_during_a_stall_are_stamped_with_their_capture_time():
    """The RTSP test server frozen for 12 s (measured): two frames captured just before the freeze arrived 5 s
    and 10 s into it."""
    frames = [(0.2 * k, 1000.0 + 0.2 * k) for k in range(20)] + [(4.0, 1009.0), (4.2, 1014.0), (4.4, 1014.2)]
    out = _run(StreamClock(), frames)
    (t1, late1), (t2, late2) = out[20], out[21]
    assert late1 and late2
    assert t1 == pytest.approx(1004.0, abs=0.01) and t2 == pytest.approx(1004.2, abs=0.02)  # + the 1000 ppm leak


def test_stamps_increase_and_never_pass_the_arrival():
    clock = StreamClock()
    frames = [(0.0, 10.0), (0.2, 10.9), (0.4, 10.95), (0.6, 11.0), (0.8, 11.2)]  # the first ones delayed
    out = _run(clock, frames)
    stamps = [t for t, _ in out]
    assert all(b > a for a, b in zip(stamps, stamps[1:], strict=False))
    assert all(t <= wall for t, (_, wall) in zip(stamps, frames, strict=True))


@pytest.mark.parametrize("pts", [float("nan"), 0.0])
def test_no_usable_time_stamp_means_the_arrival_time(pts):
    clock = StreamClock()
    out = _run(clock, [(pts, 5.0), (pts, 5.2), (pts, 5.4)])
    assert [t for t, _ in out] == [5.0, 5.2, 5.4] and not any(late for _, late in out)


def test_a_new_time_line_starts_a_new_mapping():
    clock = StreamClock()
    _run(clock, [(100.0 + 0.2 * k, 50.0 + 0.2 * k) for k in range(5)])
    t, late = clock.stamp(0.0, 60.0)  # the stream restarted its clock
    assert t == 60.0 and not late and not math.isinf(clock.last_stamp)


def test_a_lasting_delay_is_accepted_only_slowly():
    clock = StreamClock()
    _run(clock, [(0.2 * k, 0.2 * k) for k in range(10)])
    t, late = clock.stamp(2.0, 7.0)  # from now on 5 s behind
    assert late and t == pytest.approx(2.0, abs=0.01)
    t, late = clock.stamp(62.0, 67.0)  # a minute later still ~4.93 s late: the offset rose 1 ms/s
    assert late and 67.0 - t == pytest.approx(5.0 - 0.0652, abs=1e-3)
