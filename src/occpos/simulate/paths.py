"""People's paths over time: piecewise segments (walk, stand, turn on the spot), sampled vectorised.

A walking person faces the walking direction; a standing person keeps the last heading; turning segments
change the heading linearly. Walking starts from and ends at rest with a bounded acceleration (``ACCEL``,
trapezoidal speed profile) where the neighbouring segment is not a walk: a person cannot go from standing to
1.5 m/s within one frame. The segment's duration (hence every visit's timing) is kept; the cruise speed is
raised to cover the distance (``speed`` is the segment's mean speed; a short hop between close landmarks may
need a higher acceleration than ``ACCEL``). The gait phase is the walked distance divided by the stride length
(``phase = 2 pi s / stride``, accumulated per walk so strides may change), so a stride is one full left + right
cycle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from occpos.simulate.scene import PersonSpec

# m/s^2, walking acceleration from rest and deceleration to a stop (assumed: gait initiation and termination
# reach / leave the steady walking speed of ~1.2-1.5 m/s within one or two steps, ~0.5-1 s). Before this, speed
# jumped from 0 to the walking speed between two frames (10-15 m/s^2 at 10 Hz), which no person can do.
ACCEL = 2.0


@dataclass
class Timeline:
    """Segments of one person, arrays of shape (S,) / (S, 2).

    t0, t1: segment start/end (s); p0, p1: (S, 2) floor positions (m); h0, h1: headings (rad);
    walking: (S,) bool; s0: walked distance at t0 (m); phase0: gait phase at t0 (rad); stride: (S,) m.
    """

    t0: np.ndarray
    t1: np.ndarray
    p0: np.ndarray
    p1: np.ndarray
    h0: np.ndarray
    h1: np.ndarray
    walking: np.ndarray
    s0: np.ndarray
    phase0: np.ndarray
    stride: np.ndarray
    end: float                 # s, end of the last step
    appear: float              # s
    leave: bool
    visits: list[tuple[str, float, float]]   # (landmark, t_start, t_end) standing periods, s


@dataclass
class PathSample:
    """One person sampled at F times: xy (F, 2) m, heading (F,) rad, walking (F,) bool, phase (F,) rad,
    speed (F,) m/s, present (F,) bool, stride (F,) m."""

    xy: np.ndarray
    heading: np.ndarray
    walking: np.ndarray
    phase: np.ndarray
    speed: np.ndarray
    present: np.ndarray
    stride: np.ndarray


def build_timeline(person: PersonSpec) -> Timeline:
    """Turn the path steps into segments starting at ``person.appear``."""
    t, pos, h, s = person.appear, person.start.astype(float).copy(), float(person.heading), 0.0
    ph = 0.0
    rows: list[tuple] = []
    visits: list[tuple[str, float, float]] = []

    def walk_to(target: np.ndarray, speed: float, stride: float) -> None:
        nonlocal t, pos, h, s, ph
        d = float(np.linalg.norm(target - pos))
        if d < 1e-9:
            return
        h = math.atan2(target[1] - pos[1], target[0] - pos[0])
        dt = d / speed
        rows.append((t, t + dt, pos.copy(), target.copy(), h, h, True, s, ph, stride))
        t, pos, s, ph = t + dt, target.copy(), s + d, ph + 2 * math.pi * d / stride

    def stand(duration: float, turn: float) -> None:
        nonlocal t, h
        if duration <= 0:
            return
        rows.append((t, t + duration, pos.copy(), pos.copy(), h, h + turn, False, s, ph, person.stride))
        t, h = t + duration, h + turn

    for st in person.steps:
        speed = st.speed if st.speed is not None else person.speed
        if st.kind == "to":
            walk_to(st.target, speed, st.stride or person.stride)
        elif st.kind in ("pause", "turn"):
            stand(st.duration, st.turn)
        else:  # visit: walk there, stand (and turn); the standing period is the visit
            walk_to(st.target, speed, person.stride)
            t_start = t
            stand(st.duration, st.turn)
            visits.append((st.landmark, t_start, t))
    if not rows:  # a person without steps stands at the start
        rows.append((t, t, pos.copy(), pos.copy(), h, h, False, s, ph, person.stride))
    cols = list(zip(*rows, strict=True))
    return Timeline(t0=np.array(cols[0]), t1=np.array(cols[1]), p0=np.array(cols[2]), p1=np.array(cols[3]),
                    h0=np.array(cols[4]), h1=np.array(cols[5]), walking=np.array(cols[6], bool),
                    s0=np.array(cols[7]), phase0=np.array(cols[8]), stride=np.array(cols[9]), end=t,
                    appear=person.appear, leave=person.leave, visits=visits)


def sample(tl: Timeline, times: np.ndarray) -> PathSample:
    """Sample a timeline at ``times`` (F,) s -> :class:`PathSample` (positions held before/after the path)."""
    times = np.asarray(times, float)
    k = np.clip(np.searchsorted(tl.t0, times, side="right") - 1, 0, len(tl.t0) - 1)
    dur = tl.t1[k] - tl.t0[k]
    with np.errstate(invalid="ignore", divide="ignore"):
        a = np.where(dur > 0, (times - tl.t0[k]) / dur, 1.0)
    a = np.clip(a, 0.0, 1.0)
    xy = tl.p0[k] + a[:, None] * (tl.p1[k] - tl.p0[k])
    heading = tl.h0[k] + a * (tl.h1[k] - tl.h0[k])
    inside = (times >= tl.t0[k]) & (times < tl.t1[k])
    walking = tl.walking[k] & inside
    seg_len = np.linalg.norm(tl.p1[k] - tl.p0[k], axis=1)
    frac, speed = _ramped(tl, k, times, dur, seg_len)
    a = np.where(tl.walking[k], frac, a)
    xy = tl.p0[k] + a[:, None] * (tl.p1[k] - tl.p0[k])
    phase = tl.phase0[k] + 2 * math.pi * a * seg_len / tl.stride[k]
    speed = np.where(walking, speed, 0.0)
    present = times >= tl.appear - 1e-12
    if tl.leave:
        present &= times <= tl.end + 1e-12
    return PathSample(xy=xy, heading=heading, walking=walking, phase=phase, speed=speed, present=present,
                      stride=tl.stride[k])


def _ramped(tl: Timeline, k: np.ndarray, times: np.ndarray, dur: np.ndarray, seg_len: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray]:
    """Trapezoidal speed profile of walk segment ``k`` (F,) at ``times`` (F,) s -> (fraction of the segment
    walked (F,), speed (F,) m/s). A segment ramps up from rest when the previous segment is not a walk, and
    down to rest when the next is not a walk (the last one of a person who leaves walks off at speed). The
    duration is kept: cruise speed ``v`` solves ``d = v T - v^2 (n_ramps / 2) / A``; where even that cannot
    cover ``d`` the acceleration is raised to the smallest that can."""
    prev_walk = np.r_[False, tl.walking[:-1]]
    next_walk = np.r_[tl.walking[1:], tl.leave]
    r_in = (~prev_walk[k]).astype(float)
    r_out = (~next_walk[k]).astype(float)
    nr = r_in + r_out
    T = np.maximum(dur, 1e-9)
    d = seg_len
    # d = v T - v^2 nr / (2 A) has a real v only when T^2 - 2 nr d / A >= 0, i.e. A >= 2 nr d / T^2
    A = np.maximum(ACCEL, np.where(nr > 0, 2.0 * nr * d / T ** 2, ACCEL))
    with np.errstate(invalid="ignore", divide="ignore"):
        disc = np.sqrt(np.maximum(T ** 2 - 2.0 * nr * d / A, 0.0))
        v = np.where(nr > 0, (T - disc) * A / nr, d / T)
    tr = v / A  # ramp duration
    tau = np.clip(times - tl.t0[k], 0.0, T)
    t_in = np.where(r_in > 0, tr, 0.0)
    t_out = np.where(r_out > 0, tr, 0.0)
    s_in = 0.5 * A * np.minimum(tau, t_in) ** 2                              # distance while accelerating
    cruise = np.clip(tau - t_in, 0.0, np.maximum(T - t_in - t_out, 0.0))
    rem = np.clip(tau - (T - t_out), 0.0, t_out)                              # time into the deceleration
    s = s_in + v * cruise + v * rem - 0.5 * A * rem ** 2
    speed = np.where(tau < t_in, A * tau, np.where(tau > T - t_out, v - A * rem, v))
    with np.errstate(invalid="ignore", divide="ignore"):
        frac = np.where(d > 0, np.clip(s / np.where(d > 0, d, 1.0), 0.0, 1.0), 1.0)
    return frac, np.maximum(speed, 0.0)
