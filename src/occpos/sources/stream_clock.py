"""The capture time of a live stream's frame from its presentation time stamp (PTS), not its arrival.

A frame that arrives late (a camera or network that stalls and then delivers what it had buffered, measured on
the RTSP test server: frames captured before a 12 s freeze delivered 5 s and 10 s into it) must not be stamped
with its arrival time: its data are seconds old, and a safety zone deciding on it as current would be wrong.
:class:`StreamClock` maps the stream's PTS (s, the camera's clock) to the host's wall clock with the smallest
offset seen, wall - pts (the frames that came without delay), and stamps each frame with pts + offset (never later
than its arrival). A frame whose stamp is more than ``late_after`` s before its arrival is *late*: it keeps its
true capture time, so the job's latency (and the zones' latency fault) shows its age.

The offset may drift as the two clocks drift (ppm): it rises by at most ``LEAK`` s per s, so a lasting delay is
accepted as the new normal only after delay / LEAK seconds (a 5 s delay: 83 min), while a stall is always seen.
A PTS that is not finite, repeats (webcams without stamps) or goes back (a new stream time line) is not used:
the arrival time stands, and the mapping starts again.
"""

from __future__ import annotations

import math

LEAK = 1e-3      # s of offset drift accepted per s (1000 ppm, far above crystal clocks' 20-100 ppm)
MIN_STEP = 1e-3  # s: the least step between two frames' stamps (frame times strictly increase)


class StreamClock:
    """Per-connection PTS -> wall-clock mapping (one per live stream; :meth:`reset` at each reconnection)."""

    def __init__(self, late_after: float = 0.5) -> None:
        self.late_after = float(late_after)
        self.last_stamp = -math.inf  # stamps increase over the source's life (reconnections included)
        self.reset()

    def reset(self) -> None:
        self.offset: float | None = None
        self.last_pts: float | None = None
        self.last_wall = 0.0

    def stamp(self, pts: float, wall: float) -> tuple[float, bool]:
        """(capture wall clock s, late) of a frame with stream time ``pts`` s that arrived at ``wall`` s."""
        if not math.isfinite(pts) or (self.last_pts is not None and pts == self.last_pts):
            return self._monotonic(wall, wall), False
        if self.last_pts is not None and pts < self.last_pts:
            self.reset()
        offset = wall - pts
        if self.offset is None:
            self.offset = offset
        else:
            self.offset = min(offset, self.offset + LEAK * max(0.0, wall - self.last_wall))
        self.last_pts, self.last_wall = pts, wall
        captured = self._monotonic(min(wall, pts + self.offset), wall)
        return captured, wall - captured > self.late_after

    def _monotonic(self, stamp: float, wall: float) -> float:
        """``stamp``, moved to 1 ms after the previous one where the offset fell by more than a frame period (never
        past the arrival ``wall``)."""
        stamp = min(wall, max(stamp, self.last_stamp + MIN_STEP))
        self.last_stamp = stamp
        return stamp
