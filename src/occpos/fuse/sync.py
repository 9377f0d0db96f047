"""Time alignment of camera messages: the two-level synchronisation of seed 000, Algorithm 1.

Level 1: one queue per camera, kept ordered by capture time (late / out-of-order arrivals are inserted in
order, duplicates of a (camera, frame) already seen are dropped and counted; a node restart is detected, see
below). Level 2 (:meth:`TimeSync.step`):
a window ``[t_global - eps, t_global + eps]`` takes at most one message per queue (the oldest inside the window),
deletes older ones as obsolete (counted), leaves newer ones queued, and moves the reference to
``t_global = max(taken times ∪ {t_global}) + eps`` (Algorithm 1, rows 7-20). ``eps`` is half a frame period
(row 2: ε = 1000 / (2 fps) ms; seconds here).

Row 20 as printed, ``t_global = max(t~) + eps``, puts the next window at ``[max t~, max t~ + 2 eps]``: the next
frame of the newest camera lands exactly on its upper edge and any jitter pushes it out, while a camera a bit
behind the newest one falls below the lower edge (measured in ``benchmarks/bench_sync.py``). The seed's loop
compensates by iterating at twice the frame rate. occpos' default (``reference='frame'``) centres the next
window on the expected next frame instead, ``t_global = mean(t~) + 2 eps`` (one frame period after the
group's mean time), which tolerates +-eps of offset and jitter around the group; ``reference='seed'`` keeps
row 20 literally.

When to run a step is a policy of the caller. The seed runs it every ``eps`` of wall clock (row 21), which drops
any message later than about a window: :meth:`complete` supports the policy used by occpos instead (run the
step as soon as every live camera has a message in or past the window, i.e. nothing more it would take can
arrive on an ordered stream; the aggregator adds a wall-clock latency bound). Both policies are measured in
``benchmarks/bench_sync.py``. An empty window is skipped by jumping ``t_global`` to the oldest queued message
(equivalent to the seed's repeated empty iterations, minus the empty macro-messages).

**Node restarts.** A restarted edge node numbers its frames from 0 again, so frame numbers alone would drop its
first frames as duplicates. A message whose frame number is not above the camera's newest message's (the one
with the latest capture time) while its capture time is later than that message's starts a new *session* of
the camera (counted in ``restarts``): the frames remembered for duplicate detection start afresh, the previous
session's are kept aside. A true duplicate or replay repeats an old capture time, which is never later than
the camera's newest, so it is still dropped: as a ``duplicate`` when its frame is remembered in the current
session, or in the previous one with the same capture time; otherwise the usual rules apply (older than the
window: ``late``). A restarted node's frame overtaken by its successor (jitter) is not such a copy: it is
queued in order. The rule needs no extra message field (occpos-estimates/1 nodes of any version).
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field

from occpos.fuse.messages import CameraMessage

_SEEN_FRAMES = 256  # frames remembered per camera for duplicate detection (~25 s at 10 fps; measured plenty)
MAX_QUEUE = 1000    # messages kept per camera (100 s at 10 fps): a camera whose clock runs far ahead cannot
                    # grow memory without bound; the oldest are dropped and counted as 'overflow'


@dataclass
class SyncStats:
    """Counters of the synchroniser (per camera where a dict)."""

    pushed: dict[str, int] = field(default_factory=dict)
    used: dict[str, int] = field(default_factory=dict)
    obsolete: dict[str, int] = field(default_factory=dict)   # deleted by Algorithm 1 rows 12-13
    late: dict[str, int] = field(default_factory=dict)       # arrived already older than the window
    duplicate: dict[str, int] = field(default_factory=dict)  # (camera, frame) seen before
    out_of_order: dict[str, int] = field(default_factory=dict)  # arrived before an older message of its camera
    overflow: dict[str, int] = field(default_factory=dict)   # dropped because the camera's queue was full
    restarts: dict[str, int] = field(default_factory=dict)   # node restarts (frame numbers began again)
    macro: int = 0
    empty_skipped: int = 0

    def add(self, name: str, camera: str, n: int = 1) -> None:
        d = getattr(self, name)
        d[camera] = d.get(camera, 0) + n

    def total(self, name: str) -> int:
        return int(sum(getattr(self, name).values()))

    def discarded_fraction(self) -> float:
        """Share of pushed messages never used (obsolete + late), the seed's 'lost due to time sync'."""
        pushed = self.total("pushed")
        return (self.total("obsolete") + self.total("late")) / pushed if pushed else 0.0

    def to_dict(self) -> dict:
        return {"pushed": self.pushed, "used": self.used, "obsolete": self.obsolete, "late": self.late,
                "duplicate": self.duplicate, "out_of_order": self.out_of_order, "overflow": self.overflow,
                "restarts": self.restarts, "macro_messages": self.macro,
                "empty_windows_skipped": self.empty_skipped, "discarded_fraction": self.discarded_fraction()}


class _Seen:
    """Duplicate detection of one camera: frame -> capture time (s) of the current session (the last
    ``_SEEN_FRAMES`` frames), the previous session's, and the newest message's (time, frame)."""

    __slots__ = ("frames", "previous", "restart_time", "newest")

    def __init__(self) -> None:
        self.frames: dict[int, float] = {}
        self.previous: dict[int, float] = {}
        self.restart_time = float("-inf")  # capture time of the current session's first message
        self.newest: tuple[float, int] | None = None

    def check(self, frame: int, t: float) -> str:
        """'new', 'restart' (a new session begins with this message) or 'duplicate'; remembers a kept one."""
        verdict = "new"
        if self.newest is not None and t > self.newest[0] and frame <= self.newest[1]:
            self.previous, self.frames, self.restart_time = self.frames, {}, t
            verdict = "restart"
        elif frame in self.frames or (t < self.restart_time and self.previous.get(frame) == t):
            return "duplicate"
        self.frames[frame] = t
        if len(self.frames) > _SEEN_FRAMES:
            del self.frames[next(iter(self.frames))]  # dicts keep insertion order: the oldest remembered
        if self.newest is None or t > self.newest[0]:
            self.newest = (t, frame)
        return verdict


@dataclass
class MacroMessage:
    """Messages of one time window, at most one per camera. ``time``: mean capture time of the members (s)."""

    index: int
    t_global: float
    messages: list[CameraMessage]

    @property
    def time(self) -> float:
        return sum(m.time for m in self.messages) / len(self.messages) if self.messages else self.t_global

    @property
    def cameras(self) -> list[str]:
        return [m.camera for m in self.messages]


class TimeSync:
    """Per-camera ordered queues and Algorithm 1's windowing.

    Args:
        eps: half window (s), normally half a frame period.
        t_global: initial reference (s); None = the oldest queued message at the first step.
        reference: 'frame' (default) or 'seed': how row 20 moves the reference (module docstring).
    """

    def __init__(self, eps: float, t_global: float | None = None, reference: str = "frame") -> None:
        if not eps > 0:
            raise ValueError("eps must be positive")
        if reference not in ("frame", "seed"):
            raise ValueError("reference must be 'frame' or 'seed'")
        self.eps = float(eps)
        self.reference = reference
        self.t_global = t_global
        self.queues: dict[str, list[tuple[float, int, CameraMessage]]] = {}
        self._seen: dict[str, _Seen] = {}
        self._newest: dict[str, float] = {}
        self.stats = SyncStats()
        self._index = 0

    # ---------------------------------------------------------------- level 1
    def push(self, msg: CameraMessage) -> bool:
        """Queue a message in time order; False when dropped (duplicate, or older than the current window).
        A node restart (module docstring) is counted and its frames kept."""
        cam = msg.camera
        q = self.queues.setdefault(cam, [])
        verdict = self._seen.setdefault(cam, _Seen()).check(msg.frame, msg.time)
        if verdict == "duplicate":
            self.stats.add("duplicate", cam)
            return False
        if verdict == "restart":
            self.stats.add("restarts", cam)
        self.stats.add("pushed", cam)
        if self.t_global is not None and msg.time < self.t_global - self.eps:
            self.stats.add("late", cam)
            return False
        if cam in self._newest and msg.time < self._newest[cam]:
            self.stats.add("out_of_order", cam)
        self._newest[cam] = max(msg.time, self._newest.get(cam, msg.time))
        bisect.insort(q, (msg.time, msg.frame, msg))
        if len(q) > MAX_QUEUE:
            del q[0]
            self.stats.add("overflow", cam)
        return True

    def add_camera(self, camera: str) -> None:
        """Declare a camera (so :meth:`complete` waits for it before it has sent anything)."""
        self.queues.setdefault(camera, [])

    def pending(self) -> int:
        return sum(len(q) for q in self.queues.values())

    def has_pending(self) -> bool:
        """Whether any message is queued (:meth:`pending` > 0, without counting)."""
        return any(self.queues.values())

    def head_time(self) -> float | None:
        """Oldest queued capture time (s), or None when all queues are empty."""
        heads = [q[0][0] for q in self.queues.values() if q]
        return min(heads) if heads else None

    # ---------------------------------------------------------------- level 2
    def _ensure_start(self) -> bool:
        if self.t_global is None:
            t0 = self.head_time()
            if t0 is None:
                return False
            self.t_global = t0
        return True

    def complete(self, live: set[str] | None = None) -> bool:
        """True when every camera in ``live`` (default: all known) has a queued message in or past the window.

        On a time-ordered stream, the oldest message a camera has in the window has then arrived (or it has none
        there), so a step now gives the same macro-message as a step after all data has arrived.
        """
        if not self._ensure_start():
            return False
        lo = self.t_global - self.eps
        cams = self.queues.keys() if live is None else live
        for cam in cams:
            q = self.queues.get(cam)
            if not q or q[-1][0] < lo:
                return False
        return True

    def any_past(self) -> bool:
        """True when some camera already has a message past the current window."""
        if not self._ensure_start():
            return False
        hi = self.t_global + self.eps
        return any(q and q[-1][0] > hi for q in self.queues.values())

    def step(self, skip_empty: bool = True) -> MacroMessage | None:
        """One iteration of Algorithm 1; None when nothing is queued (or the window is empty and not skipped)."""
        if not self._ensure_start():
            return None
        while True:
            lo, hi = self.t_global - self.eps, self.t_global + self.eps
            taken: list[CameraMessage] = []
            for cam in sorted(self.queues):  # sorted: the same macro-message whatever the arrival order
                q = self.queues[cam]
                # rows 12-13: obsolete messages are deleted (the queue is ordered: they are at its head)
                k = bisect.bisect_left(q, (lo, -1))
                while k < len(q) and q[k][0] < lo:
                    k += 1
                if k:
                    self.stats.add("obsolete", cam, k)
                    del q[:k]
                # rows 9-11: at most one message per queue, the oldest inside the window; rows 14-15: newer stay
                if q and q[0][0] <= hi:
                    taken.append(q.pop(0)[2])
                    self.stats.add("used", cam)
            if taken:
                if self.reference == "seed":
                    self.t_global = max([m.time for m in taken] + [self.t_global]) + self.eps  # row 20
                else:  # centre the next window on the group's next frame (see the module docstring)
                    self.t_global = sum(m.time for m in taken) / len(taken) + 2 * self.eps
                macro = MacroMessage(self._index, (lo + hi) / 2, taken)
                self._index += 1
                self.stats.macro += 1
                return macro
            t0 = self.head_time()
            if t0 is None:
                self.t_global += self.eps  # row 20 with no message taken
                return None
            if not skip_empty:
                self.t_global += self.eps
                return MacroMessage(-1, (lo + hi) / 2, [])
            self.stats.empty_skipped += 1
            self.t_global = max(t0, self.t_global + self.eps)

    def drain(self) -> list[MacroMessage]:
        """Step until every queue is empty (end of offline data)."""
        out = []
        while self.pending():
            m = self.step()
            if m is None:
                break
            out.append(m)
        return out
