"""The per-zone state machine: protective / warning / clear from the rule, the restart interlock and fault.

* **Restart interlock.** Once protective, a zone stays protective until the rule's state has been better than
  protective (d - Z > S for every person) for ``restart_delay`` seconds: from the first frame of that run to the
  current frame (the time before the first such frame is not known to be clear, so it does not count).
* **Fault** when no frame has been delivered for more than ``max_age`` seconds; the zone starts in fault (no data
  yet). Fault counts as protective: leaving it goes through the restart interlock like leaving protective.
* One :class:`ZoneEvent` per state change; one :class:`ZoneDecision` per zone per frame.

Times are the frames' capture times (s). Comparisons of times allow ``TIME_EPS`` (1 ns) so that frame times such
as 0.1 * k meet a delay they reach on paper (2.0 - 1e-16 counts as 2.0).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from occpos.zones.decision import FAULT, PROTECTIVE, WARNING, Measure, People, SeparationRule
from occpos.zones.spec import ZoneFile

EVENT_FORMAT = "occpos-zone-event/1"
TIME_EPS = 1e-9  # s


@dataclass(frozen=True)
class ZoneDecision:
    """One zone at one frame (a zone_states.csv row): ``min_margin`` m (NaN with nobody) and its ``track_id``
    (-1 with nobody)."""

    frame: int
    time: float
    zone: str
    state: str
    min_margin: float
    track_id: int


@dataclass(frozen=True)
class ZoneEvent:
    """A state change (an events.jsonl line). ``distance`` / ``sigma_d`` (m) belong to the person with the smallest
    margin (None with nobody); ``track_ids`` are the people that put the zone in ``state`` (none for clear, fault
    and the interlock); ``latency`` = decision_time - capture_time (s): the age of the data decided on."""

    seq: int
    zone: str
    state: str
    previous: str | None
    frame: int | None
    capture_time: float | None
    decision_time: float
    track_ids: list[int]
    distance: float | None
    sigma_d: float | None
    reason: str

    def record(self) -> dict[str, Any]:
        """The events.jsonl object, keys in the contract's order."""
        latency = None if self.capture_time is None else self.decision_time - self.capture_time
        return {"format": EVENT_FORMAT, "seq": self.seq, "zone": self.zone, "state": self.state,
                "previous": self.previous, "frame": self.frame, "capture_time": self.capture_time,
                "decision_time": self.decision_time, "latency": latency, "track_ids": self.track_ids,
                "distance": self.distance, "sigma_d": self.sigma_d, "reason": self.reason}


@dataclass
class FrameResult:
    """What one frame (or a watchdog check) decided: ``decisions`` one per zone at a frame, ``events``."""

    decisions: list[ZoneDecision] = field(default_factory=list)
    events: list[ZoneEvent] = field(default_factory=list)


@dataclass
class _Machine:
    """One zone's memory: its state and since when (s) the rule has been better than protective (None: not)."""

    state: str = FAULT
    clear_since: float | None = None


class ZoneMonitor:
    """``monitor.step(frame, time, people)`` per delivered frame -> :class:`FrameResult`; ``expire(now)`` turns
    zones to fault when the last frame is older than ``max_age`` (``step`` calls it first)."""

    def __init__(self, zf: ZoneFile) -> None:
        self.zf = zf
        self.rule = SeparationRule(zf)
        self.names = [z.name for z in zf.zones]
        self.machines = [_Machine() for _ in zf.zones]
        self.last_frame: int | None = None
        self.last_time: float | None = None
        self.seq = 0

    def expire(self, now: float) -> list[ZoneEvent]:
        """Fault events (decided at last time + max_age) for zones not yet in fault, when ``now`` is past it."""
        if self.last_time is None or now - self.last_time <= self.zf.max_age + TIME_EPS:
            return []
        at = self.last_time + self.zf.max_age
        reason = f"no data for more than max_age = {self.zf.max_age:g} s (last frame {self.last_frame})"
        events = []
        for z, m in enumerate(self.machines):
            if m.state != FAULT:
                events.append(self._event(z, FAULT, reason, self.last_frame, self.last_time, at))
                m.clear_since = None
        return events

    def step(self, frame: int, time: float, people: People) -> FrameResult:
        """One delivered frame (capture ``time`` s, non-decreasing) -> decisions for every zone, events."""
        return self.step_forced(frame, time, people, {})

    def _next(self, z: int, meas: Measure, time: float) -> tuple[str, str, bool]:
        """The zone's state after this frame, why, and whether the restart interlock holds it protective."""
        m, raw = self.machines[z], meas.raw[z]
        if raw == FAULT:                                    # a moving zone without a machine pose
            m.clear_since = None
            return FAULT, meas.faults[z], False
        if raw == PROTECTIVE:
            m.clear_since = None
            return PROTECTIVE, _why(self.rule, meas, z), False
        if m.state not in (PROTECTIVE, FAULT):
            return raw, _why(self.rule, meas, z), False
        if m.clear_since is None:
            m.clear_since = time
        held = time - m.clear_since
        if held + TIME_EPS >= self.zf.restart_delay:
            m.clear_since = None
            return raw, _why(self.rule, meas, z), False
        return PROTECTIVE, (f"restart interlock after {m.state}: d - Z > S for {held:.3f} of "
                            f"restart_delay = {self.zf.restart_delay:g} s"), True

    def _event(self, z: int, state: str, reason: str, frame: int | None, capture: float | None,
               decided: float, meas: Measure | None = None, caused: bool = False) -> ZoneEvent:
        """Record a state change of zone z; ``caused``: the people of ``meas`` put it there (not the interlock)."""
        m = self.machines[z]
        w = int(meas.worst[z]) if meas is not None else -1
        self.seq += 1
        ev = ZoneEvent(self.seq, self.names[z], state, m.state, frame, capture, decided,
                       _culprits(self.rule, meas, z, state) if meas is not None and caused else [],
                       float(meas.d[w, z]) if meas is not None and w >= 0 else None,
                       float(meas.sigma_d[w, z]) if meas is not None and w >= 0 else None, reason)
        m.state = state
        return ev


    # ------------------------------------------------------------------ live additions (occpos.app.zone_live)
    def step_forced(self, frame: int, time: float, people: People, faults: dict[int, str]) -> FrameResult:
        """:meth:`step`, except that every zone index of ``faults`` is decided fault with that reason (the live
        fault causes: stale cameras, latency over budget, an uncovered band, a failed backend). A forced fault
        clears the zone's restart-interlock run, so leaving it goes through ``restart_delay`` like leaving
        protective; the other zones are decided exactly as :meth:`step` decides them."""
        if self.last_time is not None and time < self.last_time:
            raise ValueError(f"frame {frame}: time {time} s is before the previous frame's {self.last_time} s")
        out = FrameResult(events=self.expire(time))
        meas = self.rule.measure(people, time)
        for z in range(len(self.machines)):
            m = self.machines[z]
            if z in faults:
                m.clear_since = None
                state = FAULT
                if m.state != FAULT:
                    out.events.append(self._event(z, FAULT, faults[z], frame, time, time, meas))
            else:
                state, reason, held = self._next(z, meas, time)
                if state != m.state:
                    out.events.append(self._event(z, state, reason, frame, time, time, meas, not held))
            w = int(meas.worst[z])
            out.decisions.append(ZoneDecision(frame, time, self.names[z], state,
                                              float(meas.min_margin[z]) if w >= 0 else float("nan"),
                                              int(people.track_id[w]) if w >= 0 else -1))
        self.last_frame, self.last_time = frame, time
        return out

    def force_fault(self, reason: str, decided: float) -> list[ZoneEvent]:
        """Every zone not yet in fault turns fault now (decided at ``decided`` s, the last frame's number and
        time as its data): a failed backend, the end of the job."""
        events = []
        for z, m in enumerate(self.machines):
            m.clear_since = None
            if m.state != FAULT:
                events.append(self._event(z, FAULT, reason, self.last_frame, self.last_time, decided))
        return events

    def reset_interlock(self, zone: str) -> bool:
        """Release zone ``zone``'s restart interlock early (an operator's reset): only when the zone is held
        protective by the interlock alone (the rule has given better than protective since its last frame);
        takes effect at the next frame. False (nothing changed) otherwise: somebody is inside S, or the zone is
        clear already, or no frame has been seen since it went protective / fault."""
        z = self.names.index(zone)
        m = self.machines[z]
        if m.state not in (PROTECTIVE, FAULT) or m.clear_since is None:
            return False
        m.clear_since = float("-inf")
        return True


def _culprits(rule: SeparationRule, meas: Measure, z: int, state: str) -> list[int]:
    """Track ids that put zone z in ``state``: margin <= 0 (protective) or <= warning_margin (warning)."""
    limit = {PROTECTIVE: 0.0, WARNING: float(rule.warning[z])}.get(state)
    if limit is None:
        return []
    return [int(t) for t in meas.people.track_id[meas.margin[:, z] <= limit]]


def _why(rule: SeparationRule, meas: Measure, z: int) -> str:
    """A one-line reason for the rule's state of zone z, naming the person with the smallest margin."""
    w = int(meas.worst[z])
    if w < 0:
        return "nobody tracked"
    p = meas.people
    who = f"track {int(p.track_id[w])}{' (coasting)' if bool(p.predicted[w]) else ''}"
    d, dz = float(meas.d[w, z]), float(meas.d[w, z] - rule.z_factor * meas.sigma_d[w, z])
    s = float(rule.separation[z])
    where = "inside the zone" if d == 0 else f"d = {d:.3f} m"
    state = meas.raw[z]
    if state == PROTECTIVE:
        return f"{who} {where}, d - Z = {dz:.3f} m <= S = {s:.3f} m"
    sw = s + float(rule.warning[z])
    if state == WARNING:
        return f"{who} {where}, d - Z = {dz:.3f} m <= S + warning_margin = {sw:.3f} m"
    return f"nearest {who} {where}, d - Z = {dz:.3f} m > S + warning_margin = {sw:.3f} m"
