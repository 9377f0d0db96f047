"""Real-time pacing of a recorded input (``occpos track --keypoints F --realtime``).

:func:`paced` yields the items of an iterator no earlier than their frame times say, counted from the first
item: item k is yielded at wall time ``start + (t_k - t_0)``. It sleeps only for the time still missing (frame time
minus elapsed), so it is never faster than the times; a frame that is already late (the job was slower than the
recording) is yielded at once, never dropped, and the next frames are not hurried to catch up beyond their own
times. A time that is not finite or goes backwards is not waited for.
"""

from __future__ import annotations

import math
import time as _time
from collections.abc import Callable, Iterable, Iterator
from typing import TypeVar

T = TypeVar("T")


def paced(items: Iterable[T], time_of: Callable[[T], float], *, clock: Callable[[], float] = _time.monotonic,
          sleep: Callable[[float], None] = _time.sleep) -> Iterator[T]:
    """``items`` yielded at their times (s, ``time_of(item)``) relative to the first one, on ``clock`` (s)."""
    start: float | None = None
    t0 = 0.0
    for item in items:
        t = float(time_of(item))
        if start is None:
            start, t0 = clock(), t
        elif math.isfinite(t):
            wait = start + (t - t0) - clock()
            if wait > 0:
                sleep(wait)
        yield item
