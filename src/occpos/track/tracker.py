"""Multi-person tracker in floor metres: Kalman prediction, gated two-pass Hungarian association, track life.

One :meth:`Tracker.step` per frame (or per fused time window):

1. every track's filter is predicted to the frame time (variable dt from the timestamps; all tracks at once in a
   :class:`occpos.track.kalman.KalmanBank`, whose rows follow ``Tracker.tracks``);
2. pass 1: detections with ``score >= track.high_score`` against all tracks (cost: Mahalanobis on the floor
   + ``image_cost_weight`` x (1 - OKS) in the image; gated; Hungarian);
3. pass 2 (ByteTrack, Zhang et al. 2022): detections with ``low_score <= score < high_score`` (partly hidden
   people score low) against the confirmed tracks left over from pass 1; low detections never start tracks;
4. recovery (``track.recover``, OC-SORT's observation-centric recovery): a confirmed track seen in the previous
   frame that both passes left unmatched may take a free first-pass detection near where it was last seen, and
   restarts its motion there (its prediction failed: a turn, a video that dropped frames);
5. matched tracks are updated with ``R`` = the frame-to-frame part of the estimate's covariance (plus
   ``meas_sigma_floor``^2 I) and feed their :class:`HeightFilter` with
   ``estimate.height_measurement``; unmatched high detections start tentative tracks, each at its new track's
   height (re-estimated when its own height measurement gives the track another one);
6. life cycle: a tentative track is confirmed after ``birth_hits`` consecutive hits and deleted on its first
   miss; a confirmed track that misses coasts on its prediction (rows flagged ``predicted``, covariance growing)
   until ``max_coast`` seconds after its last update, then is deleted; with an ``in_view`` test (the track
   pipeline gives one from the camera) a coasting track whose prediction leaves the image is deleted at once.

Covariance of a row: the filter's position covariance plus the slow part of the track's last estimate
(``PersonEstimate.cov_slow``: the person's height and proportions against the body model), which is the same in
every frame and so not averaged down by the filter; a coasting track keeps it while its prediction grows.

Choice: tentative tracks are not output (no rows) — a safety consumer should not see one-frame false
detections; track ids are given at confirmation, so they are dense (1, 2, 3, ...).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from occpos.config import HeightConfig, TrackConfig
from occpos.estimate.records import PersonEstimate
from occpos.track.association import assign, gated_cost, keypoint_box_iou, mahalanobis2, oks, weak_detections
from occpos.track.kalman import KalmanBank

# re-estimate callback: (detection index, height m, height sigma m) -> new estimate or None (keep the old)
Reestimate = Callable[[int, float, float], "PersonEstimate | None"]
# negative evidence: (N, 2) floor positions m -> (N,) probability that a person there was missed this frame
MissEvidence = Callable[[np.ndarray], np.ndarray]

# m: re-estimate only when the track's height differs from the one used by more than this. A height error dh
# moves a keypoint's floor point by ~dh * ratio / tan(elevation) (GUIDE sec. 3): <= 2 cm for 5 mm at the PETS
# camera's ~16 deg, well under track.meas_sigma_floor, while the sliding window moves by a few mm per frame.
_HEIGHT_TOL = 5e-3
# IoU of keypoint boxes above which a detection is taken to be the same person as a track of the previous frame
# for the height hint: measured here on PETS (7 fps, ~75 px people walking ~10 px per frame) consecutive boxes of
# one person overlap with IoU ~0.5-0.8; 0.4 keeps the hint right in nearly all cases (a wrong hint only costs
# one re-estimate after association)
_HINT_IOU = 0.4


@dataclass
class TrackOutput:
    """One row of positions.csv: a confirmed track at one frame.

    Attributes: frame, time (s); track_id; x, y, z (m); cov (2, 2) m^2 of (x, y); vx, vy (m/s); speed (m/s);
    heading (rad, atan2(vy, vx)); state 'standing' | 'moving'; height (m) and whether it was measured;
    n_used keypoints; predicted (True while coasting without a detection); method; cameras (fusion: the
    contributing cameras, ';'-separated; '' on predicted rows and for single-camera tracks).
    """

    frame: int
    time: float
    track_id: int
    x: float
    y: float
    z: float
    cov: np.ndarray
    vx: float
    vy: float
    speed: float
    heading: float
    state: str
    height: float
    height_known: bool
    n_used: int
    predicted: bool
    method: str
    cameras: str = ""


@dataclass
class StepResult:
    """What one :meth:`Tracker.step` produced.

    Attributes:
        rows: the confirmed tracks' rows at this frame.
        estimates: the frame's estimates after re-estimation at their track's height (same order as given).
        track_ids: per estimate, the track id it was given (0 = a tentative track, -1 = unmatched).
    """

    rows: list[TrackOutput]
    estimates: list[PersonEstimate]
    track_ids: list[int]


@dataclass
class _Measurements:
    """The frame's estimates as arrays: xy (N, 2) m; cov (N, 2, 2) m^2 = the frame-to-frame part of each
    estimate's covariance with ``meas_sigma_floor``^2 I added (= :meth:`Tracker._R` of each: the update); gate_cov
    (N, 2, 2) m^2 the same with ``max(gate_sigma_floor, meas_sigma_floor)``^2 I instead, plus the slow part of
    every estimate made at the population default height (association, see :meth:`of`); floor2 m^2."""

    xy: np.ndarray
    cov: np.ndarray
    gate_cov: np.ndarray
    floor2: float

    @classmethod
    def of(cls, estimates: list[PersonEstimate], sigma_floor: float, gate_floor: float) -> _Measurements:
        """The arrays of ``estimates``. Why the gate adds the slow part of a default-height estimate: the slow part
        is mostly the person's height error along the rays, which cancels against a track only when the detection
        was estimated at that track's own height (the stage's height hint; the update re-estimates a matched
        detection at its track's height first). A detection whose hint failed (its keypoint box changed, e.g. an
        arm swung out) was estimated at ``height.default``, and it lies ``(H_track - H_default) dxy/dH`` from the
        track: the population height spread its slow part carries (PETS development frames 400-794: a person
        ~1.59 m tall was estimated 0.42 m along the ray from his track, fell outside the fast-only gate and started
        a duplicate track while the old one coasted for 2 s)."""
        n = len(estimates)
        floor2 = float(sigma_floor) ** 2
        gate2 = max(float(gate_floor) ** 2, floor2)
        xy = np.array([e.xy for e in estimates], float).reshape(n, 2)
        fast = np.array([e.fast_cov() for e in estimates], float).reshape(n, 2, 2)
        other = np.array([0.0 if e.height_known else 1.0 for e in estimates]).reshape(n, 1, 1)
        slow = np.array([e.slow_cov() for e in estimates], float).reshape(n, 2, 2)
        return cls(xy, fast + floor2 * np.eye(2), fast + other * slow + gate2 * np.eye(2), floor2)


@dataclass
class HistoryStep:
    """What the RTS smoother needs of one output row: the row, the filtered state (4,) and covariance (4, 4), and
    the slow error (2, 2) m^2 added to the row's position covariance."""

    row: TrackOutput
    x: np.ndarray
    P: np.ndarray
    cov_slow: np.ndarray = field(default_factory=lambda: np.zeros((2, 2)))


@dataclass
class Track:
    """Internal state of one track (tentative or confirmed); its Kalman state is the tracker's bank row."""

    height: Any                     # occpos.estimate.height.HeightFilter
    first_frame: int
    first_time: float
    last_frame: int
    last_time: float                # time of the last update (detection), s
    keypoints: np.ndarray           # (17, 3) of the last matched detection
    method: str
    n_used: int
    z: float
    track_id: int = 0               # 0 while tentative
    hits: int = 1
    updates: int = 1
    predicted_rows: int = 0
    existence: float = 1.0          # product of the miss probabilities over the current coasting run
    cameras: str = ""               # the last matched (fused) estimate's contributing cameras
    cov_slow: np.ndarray = field(default_factory=lambda: np.zeros((2, 2)))  # m^2, the last estimate's slow part
    history: list[HistoryStep] = field(default_factory=list)
    last_xy: np.ndarray = field(default_factory=lambda: np.zeros(2))  # m, the filtered position at the last update
    last_P: np.ndarray = field(default_factory=lambda: np.zeros((2, 2)))  # m^2, its covariance

    @property
    def confirmed(self) -> bool:
        return self.track_id > 0


def _measured(height: Any) -> bool:
    """The height object's height is worth estimating with: known, or (HeightFilter) measured at least once."""
    return bool(height.known or getattr(height, "measured", False))


def _first(a: Any, b: Any) -> Any:
    """``a`` unless it is None."""
    return b if a is None else a


def _feed_height(height: Any, est: PersonEstimate) -> None:
    """One estimate's height measurement (and, when the estimator measured them, its per-keypoint heights for
    the personal body profile) into a track's height object."""
    if est.keypoint_heights is None:
        height.update(est.height_measurement)
    else:
        height.update(est.height_measurement, est.keypoint_heights)


class Tracker:
    """Tracks people on the floor from per-frame :class:`PersonEstimate` lists.

    ``Tracker(cfg.track, cfg.height).step(frame, time, estimates) -> StepResult`` (``.rows``: the confirmed
    tracks' :class:`TrackOutput`). ``keep_history``
    stores every output row with its filter state for :func:`occpos.track.smoother.smooth_tracks`.
    ``height_factory`` builds a track's height filter (default: ``HeightFilter(height_cfg)``).
    """

    def __init__(self, cfg: TrackConfig, height_cfg: HeightConfig, *, keep_history: bool | None = None,
                 height_factory: Callable[[], Any] | None = None,
                 in_view: Callable[[np.ndarray], np.ndarray] | None = None, min_existence: float = 0.0) -> None:
        self.cfg = cfg
        self.height_cfg = height_cfg
        self.keep_history = bool(cfg.smooth if keep_history is None else keep_history)
        if height_factory is None:
            from occpos.estimate.height import HeightFilter

            def height_factory() -> Any:
                return HeightFilter(height_cfg)
        self._height_factory = height_factory
        self.in_view = in_view  # (N, 2) floor m -> (N,) bool; a coasting track leaving the view is deleted
        # a coasting track whose product of step()'s miss_evidence over its coasting frames falls below this ends
        self.min_existence = float(min_existence)
        self.tracks: list[Track] = []
        self.bank = KalmanBank(cfg.process_noise)  # row k: the Kalman state of self.tracks[k]
        self.finished: list[dict] = []          # summaries of deleted confirmed tracks
        self.histories: dict[int, list[HistoryStep]] = {}  # track id -> rows (keep_history only)
        self._next_id = 1
        self._last_time: float | None = None
        self.frames = 0
        self._last_frame_seen: int | None = None
        self._recovered: set[int] = set()  # this frame's tracks matched by the recovery pass (tracks indices)

    def _R(self, est: PersonEstimate) -> np.ndarray:
        """(2, 2) measurement covariance of an estimate: the frame-to-frame part of its own
        (:meth:`PersonEstimate.fast_cov`; the slow part is added to the rows instead, since no filter averages it
        out) plus ``meas_sigma_floor``^2 I.

        Measured here on PETS S2.L1 (frames 400-794, benchmarks/evaluate_pets.py): the per-frame covariances are
        overconfident against the foot-point truth (NEES median 4.5-6 where 1.39 is expected for 2 dof), which
        made the Mahalanobis gate drop true matches and spawn duplicate tracks; the floor fixes that.
        """
        floor = self.cfg.meas_sigma_floor
        return est.fast_cov() + floor ** 2 * np.eye(2)

    def _slow(self, t: Track) -> np.ndarray:
        """(2, 2) m^2 the slow error a row of ``t`` carries: its last estimate's ``cov_slow`` plus
        ``track.slow_sigma_floor``^2 I."""
        return t.cov_slow + self.cfg.slow_sigma_floor ** 2 * np.eye(2)

    def state(self, track: Track) -> tuple[np.ndarray, np.ndarray]:
        """(4,) state (x, y, vx, vy) and (4, 4) covariance of one of ``self.tracks`` (copies)."""
        k = next(k for k, t in enumerate(self.tracks) if t is track)
        return self.bank.x[k].copy(), self.bank.P[k].copy()

    # ------------------------------------------------------------------ association
    def _match(self, rows: np.ndarray, dets: list[int], meas_xy: np.ndarray, meas_cov: np.ndarray,
               estimates: list[PersonEstimate], fresh_frame: int | None) -> list[tuple[int, int]]:
        """Gated Hungarian between the tracks of bank ``rows`` (T,) and the detections ``dets`` (indices into
        ``estimates``; ``meas_xy`` (N, 2) m and ``meas_cov`` (N, 2, 2) m^2 of all estimates, with the floor)
        -> (row, detection index) pairs."""
        if len(rows) == 0 or not dets:
            return []
        cfg = self.cfg
        pred_xy = self.bank.x[rows, :2]                                              # (T, 2)
        pred_cov = self.bank.P[rows, :2, :2]                                         # (T, 2, 2)
        m_xy, m_cov = meas_xy[dets], meas_cov[dets]                                  # (D, 2), (D, 2, 2)
        d2 = mahalanobis2(pred_xy, pred_cov, m_xy, m_cov)
        dist = np.linalg.norm(m_xy[None] - pred_xy[:, None], axis=-1)
        img = None
        if cfg.image_cost_weight > 0:
            tk = np.array([self.tracks[r].keypoints for r in rows])
            dk = np.array([estimates[d].keypoints for d in dets])
            img = 1.0 - oks(tk, dk)
            # keypoints of a track not seen in the previous frame are stale: no image information
            stale = np.array([self.tracks[r].last_frame != fresh_frame for r in rows])
            img[stale] = 0.5
        cost, allowed = gated_cost(d2, dist, img, cfg.gate_mahalanobis, cfg.gate_metres, cfg.image_cost_weight)
        return [(int(rows[r]), dets[c]) for r, c in assign(cost, allowed)]

    # ------------------------------------------------------------------ step
    def step(self, frame: int, time: float, estimates: list[PersonEstimate],
             reestimate: Reestimate | None = None, miss_evidence: MissEvidence | None = None) -> StepResult:
        """Advance all tracks to ``time`` (s) with this frame's estimates; returns the confirmed tracks' rows, the
        estimates after re-estimation and the track id each estimate was given.

        ``reestimate(i, height, sigma)`` is called for a detection matched to a track whose height differs from
        the one the estimate used, so the floor position uses the person's own height. ``miss_evidence`` (N, 2)
        floor m -> (N,) probability that a person there was missed this frame: a coasting track whose product over
        its coasting frames falls below ``min_existence`` is deleted (None = no such evidence).
        """
        estimates = list(estimates)
        self.bank.predict_to(time)
        meas = _Measurements.of(estimates, self.cfg.meas_sigma_floor, self.cfg.gate_sigma_floor)
        matches, high = self._associate(estimates, meas)
        recovered = self._recover(matches, high, meas, time) if self.cfg.recover else []
        self._recovered = {k for k, _ in recovered}
        matches += recovered
        track_ids = [-1] * len(estimates)
        self._update(frame, time, matches, estimates, meas, reestimate, track_ids)
        matched_tracks = {k for k, _ in matches}
        self._retire(time, matched_tracks, miss_evidence)
        matched_dets = {d for _, d in matches}
        self._birth(frame, time, [d for d in high if d not in matched_dets], estimates, meas, track_ids,
                    reestimate)
        rows = [self._row(t, k, frame, time) for k, t in enumerate(self.tracks) if t.confirmed]
        self._last_frame_seen = frame
        self._last_time = float(time)
        self.frames += 1
        return StepResult(rows, estimates, track_ids)

    def _passes(self, estimates: list[PersonEstimate], meas: _Measurements) -> tuple[list[int], list[int]]:
        """Detection indices of the first (high score, precise) and second (low score or vague) pass."""
        cfg = self.cfg
        high = [i for i, e in enumerate(estimates) if e.score >= cfg.high_score]
        low = [i for i, e in enumerate(estimates) if cfg.low_score <= e.score < cfg.high_score]
        if cfg.weak_sigma > 0 and estimates:
            # vague detections (long viewing rays) wait for the second pass: a track takes a precise detection
            # over a vague one that is nearer in Mahalanobis terms only because it is vague, and they start no
            # tracks (bench scene, 4 fused cameras: a vague single-camera detection took a turning person's
            # track, whose precise detection 0.36 m away then started a duplicate track)
            wk = weak_detections(meas.cov - meas.floor2 * np.eye(2), cfg.weak_sigma)
            low = sorted(low + [i for i in high if wk[i]])
            high = [i for i in high if not wk[i]]
        return high, low

    def _associate(self, estimates: list[PersonEstimate], meas: _Measurements
                   ) -> tuple[list[tuple[int, int]], list[int]]:
        """Both association passes -> (track index, detection index) pairs, and the first pass's detections."""
        high, low = self._passes(estimates, meas)
        tracks, prev = self.tracks, self._last_frame_seen
        if self.cfg.confirmed_first:
            # ByteTrack's order: confirmed tracks take the high-score detections first, tentative tracks get the
            # rest (a duplicate tentative track cannot take an established track's person)
            conf = np.array([k for k, t in enumerate(tracks) if t.confirmed], int)
            matches = self._match(conf, high, meas.xy, meas.gate_cov, estimates, prev)
            taken = {d for _, d in matches}
            tent = np.array([k for k, t in enumerate(tracks) if not t.confirmed], int)
            matches += self._match(tent, [d for d in high if d not in taken], meas.xy, meas.gate_cov, estimates,
                                   prev)
        else:
            matches = self._match(np.arange(len(tracks)), high, meas.xy, meas.gate_cov, estimates, prev)
        matched_tracks = {k for k, _ in matches}
        rest = np.array([k for k, t in enumerate(tracks) if k not in matched_tracks and t.confirmed], int)
        matches += self._match(rest, low, meas.xy, meas.gate_cov, estimates, prev)
        return matches, high

    def _recover(self, matches: list[tuple[int, int]], high: list[int], meas: _Measurements, time: float
                 ) -> list[tuple[int, int]]:
        """Recovery pass (OC-SORT's observation-centric recovery, Cao et al. 2023, CVPR): the confirmed tracks that
        were seen in the previous frame and that both passes left unmatched, against the first-pass detections
        nobody took, gated around where each track was last *seen* (its filtered position at its last update, whose
        covariance grows by ``speed_sigma`` x the time since: any walking speed,
        :data:`occpos.track.kalman.INIT_SPEED_SIGMA`) instead of its prediction, and within ``gate_metres`` of it.
        Only tracks lost in this very frame: their prediction just failed, while a track coasting for longer is
        hidden or gone, and a detection near where it was last seen is more likely someone else (simulated
        crossing, development seed 1: a one-frame detection 0.9 s after a person left revived their track, which
        then coasted 2 s more). Why: a prediction fails where the motion model does (a young track's velocity
        from 3 hits, a turn, a video that drops frames: PETS development frame 404, where every person jumps ~19 px,
        4.7x the median frame-to-frame motion); the track then lost its person, who started a duplicate track while
        the old one coasted on for ``max_coast``. A recovered track restarts its motion at the detection
        (:meth:`KalmanBank.reset`) and keeps its id and height. -> (track index, detection index) pairs."""
        cfg = self.cfg
        matched = {k for k, _ in matches}
        taken = {d for _, d in matches}
        prev = self._last_frame_seen
        lost = np.array([k for k, t in enumerate(self.tracks)
                         if k not in matched and t.confirmed and t.last_frame == prev], int)
        free = [d for d in high if d not in taken]
        if len(lost) == 0 or not free:
            return []
        last = np.array([self.tracks[k].last_xy for k in lost], float)                  # (T, 2) m
        dt = np.array([time - self.tracks[k].last_time for k in lost], float)            # (T,) s
        grow = (self.bank.speed_sigma * np.maximum(dt, 0.0)) ** 2                        # (T,) m^2
        P = np.array([self.tracks[k].last_P for k in lost], float) + grow[:, None, None] * np.eye(2)
        d2 = mahalanobis2(last, P, meas.xy[free], meas.gate_cov[free])
        dist = np.linalg.norm(meas.xy[free][None] - last[:, None], axis=-1)
        cost, allowed = gated_cost(d2, dist, None, cfg.gate_mahalanobis, cfg.gate_metres, 0.0)
        return [(int(lost[r]), free[c]) for r, c in assign(cost, allowed)]

    def _update(self, frame: int, time: float, matches: list[tuple[int, int]], estimates: list[PersonEstimate],
                meas: _Measurements, reestimate: Reestimate | None, track_ids: list[int]) -> None:
        """Kalman update of the matched tracks (re-estimating a detection at its track's height first)."""
        upd_rows = np.array([k for k, _ in matches], int)
        upd_z = meas.xy[[d for _, d in matches]]                                         # (M, 2)
        upd_R = meas.cov[[d for _, d in matches]]                                        # (M, 2, 2)
        for m, (k, d) in enumerate(matches):
            t = self.tracks[k]
            est = estimates[d]
            _feed_height(t.height, est)
            new = self._at_track_height(t, d, est, reestimate)
            if new is not None:
                estimates[d] = est = new
                upd_z[m], upd_R[m] = np.asarray(est.xy, float).reshape(2), self._R(est)
            t.last_frame, t.last_time = frame, float(time)
            t.keypoints, t.method, t.n_used, t.z = est.keypoints, est.method, int(est.n_used), float(est.z)
            t.cameras, t.cov_slow = est.cameras, est.slow_cov()
            t.hits += 1
            t.updates += 1
            t.existence = 1.0
            if not t.confirmed and t.hits >= self.cfg.birth_hits:
                self._confirm(t)
            track_ids[d] = t.track_id
        restart = np.array([k in self._recovered for k in upd_rows.tolist()], bool)
        self.bank.update(upd_rows[~restart], upd_z[~restart], upd_R[~restart])
        self.bank.reset(upd_rows[restart], upd_z[restart], upd_R[restart], time)
        for k in upd_rows.tolist():
            self.tracks[k].last_xy, self.tracks[k].last_P = self.bank.x[k, :2].copy(), self.bank.P[k, :2, :2].copy()

    def _retire(self, time: float, matched_tracks: set[int], miss_evidence: MissEvidence | None) -> None:
        """Life cycle of the unmatched tracks: tentative ones are deleted, confirmed ones coast until
        ``max_coast``, leaving the view (``in_view``) or the cameras' negative evidence (``miss_evidence``)."""
        tracks = self.tracks
        coasting = [k for k, t in enumerate(tracks) if k not in matched_tracks and t.confirmed]
        gone: set[int] = set()
        if self.in_view is not None and coasting:
            seen = self.in_view(self.bank.x[coasting, :2])
            gone = {k for k, v in zip(coasting, seen, strict=True) if not v}
        if miss_evidence is not None and coasting:
            # the probability that the cameras missed a real person at each coasting track's position, per frame:
            # multiplied up over the track's coasting frames (reset by an update), the track ends below the bound
            p = miss_evidence(self.bank.x[coasting, :2])
            for k, pk in zip(coasting, p.tolist(), strict=True):
                tracks[k].existence *= pk
                if tracks[k].existence < self.min_existence:
                    gone.add(k)
        keep: list[int] = []
        for k, t in enumerate(tracks):
            if k in matched_tracks:
                keep.append(k)
            elif not t.confirmed:
                continue                                  # tentative + miss: deleted
            elif k in gone:
                # predicted out of the camera's view (it walked out), or the cameras see nobody there
                self._finish(t, "left view" if t.existence >= self.min_existence else "not seen")
            elif time - t.last_time > self.cfg.max_coast:
                self._finish(t)
            else:
                t.hits = 0                                # consecutive-hit counter restarts after a miss
                keep.append(k)
        self.tracks = [tracks[k] for k in keep]
        if len(keep) != len(tracks):
            self.bank.select(np.array(keep, int))

    def _birth(self, frame: int, time: float, born: list[int], estimates: list[PersonEstimate],
               meas: _Measurements, track_ids: list[int], reestimate: Reestimate | None = None) -> None:
        """Tentative tracks for the unmatched first-pass detections ``born`` (confirmed at once if birth_hits 1).

        A detection whose height measurement gives the new track a height other than the one it was estimated at
        is re-estimated at the track's height first, as :meth:`_update` does for a matched one: every position a
        track's filter sees is then at the track's height. Otherwise the first position (at ``height.default``)
        and the next ones (at the measured height) differ along the ray by ``dH dxy/dH``, which the filter took as
        velocity (PETS development frames 400-794: 0.42 m between the first two frames of a 1.59 m person gave a
        new track 3.3 m/s, its prediction lost the person two frames later and it coasted on for 2 s)."""
        xy, cov = meas.xy[born].copy(), meas.cov[born].copy()
        for m, d in enumerate(born):
            est = estimates[d]
            t = Track(height=self._height_factory(), first_frame=frame, first_time=float(time),
                      last_frame=frame, last_time=float(time), keypoints=est.keypoints, method=est.method,
                      n_used=int(est.n_used), z=float(est.z), cameras=est.cameras)
            _feed_height(t.height, est)
            new = self._at_track_height(t, d, est, reestimate)
            if new is not None:
                estimates[d] = est = new
                xy[m], cov[m] = np.asarray(est.xy, float).reshape(2), self._R(est)
            t.cov_slow = est.slow_cov()
            t.last_xy, t.last_P = xy[m].copy(), cov[m].copy()
            if self.cfg.birth_hits <= 1:
                self._confirm(t)
            self.tracks.append(t)
            track_ids[d] = t.track_id
        self.bank.add(xy, cov, time)

    def _at_track_height(self, t: Track, d: int, est: PersonEstimate, reestimate: Reestimate | None
                         ) -> PersonEstimate | None:
        """Detection ``d`` (estimate ``est``) re-estimated at track ``t``'s height when that is measured and differs
        from the one ``est`` used by more than :data:`_HEIGHT_TOL`; None when not needed or not possible. What the
        new estimate did not measure, the first one may have (e.g. the stage's height measurement for a method
        that does not measure)."""
        if reestimate is None or not _measured(t.height) or (
                math.isfinite(est.height) and abs(t.height.height - est.height) <= _HEIGHT_TOL):
            return None
        new = reestimate(d, float(t.height.height), float(t.height.sigma))
        if new is None:
            return None
        return dataclasses.replace(new, height_measurement=_first(new.height_measurement, est.height_measurement),
                                   keypoint_heights=_first(new.keypoint_heights, est.keypoint_heights))

    def height_hint_filters(self, keypoints: np.ndarray) -> list[Any]:
        """(P, 17, 3) keypoints of this frame's people -> per person the height object (``height_factory``'s:
        ``.height``, ``.sigma``, and with :class:`~occpos.estimate.height.HeightFilter` ``.profile``) of the
        track to estimate it with, or None.

        A person whose keypoint box overlaps (IoU >= ``_HINT_IOU``) that of a track seen in the previous frame
        with a known height gets that track's, so the estimate is usually right the first time and the
        tracker's re-estimate callback is not needed.
        """
        out: list[Any] = [None] * len(keypoints)
        fresh = [t for t in self.tracks if t.last_frame == self._last_frame_seen and _measured(t.height)]
        if not fresh or len(keypoints) == 0:
            return out
        o = keypoint_box_iou(np.array([t.keypoints for t in fresh]), np.asarray(keypoints, float))  # (T, P)
        best = np.argmax(o, axis=0)
        for p in range(len(keypoints)):
            if o[best[p], p] >= _HINT_IOU:
                out[p] = fresh[best[p]].height
        return out

    def _confirm(self, t: Track) -> None:
        t.track_id = self._next_id
        self._next_id += 1

    def _row(self, t: Track, k: int, frame: int, time: float) -> TrackOutput:
        """The output row of ``t``, bank row ``k``."""
        predicted = t.last_frame != frame
        if predicted:
            t.predicted_rows += 1
        px, py, vx, vy = self.bank.x[k].tolist()
        speed = math.hypot(vx, vy)
        row = TrackOutput(frame=int(frame), time=float(time), track_id=t.track_id, x=px, y=py,
                          z=t.z, cov=self.bank.P[k, :2, :2] + self._slow(t), vx=vx, vy=vy, speed=speed,
                          heading=math.atan2(vy, vx),
                          state="moving" if speed >= self.cfg.standing_speed else "standing",
                          height=float(t.height.height), height_known=bool(t.height.known), n_used=t.n_used,
                          predicted=predicted, method=t.method, cameras="" if predicted else t.cameras)
        if self.keep_history:
            self.histories.setdefault(t.track_id, []).append(HistoryStep(row, self.bank.x[k].copy(),
                                                                         self.bank.P[k].copy(), self._slow(t)))
        return row

    # ------------------------------------------------------------------ bookkeeping
    def _summary(self, t: Track, status: str) -> dict:
        return {"track_id": t.track_id, "status": status, "first_frame": t.first_frame,
                "last_frame": t.last_frame, "first_time": t.first_time, "last_time": t.last_time,
                "lifetime_s": t.last_time - t.first_time, "updates": t.updates,
                "predicted_rows": t.predicted_rows, "height": float(t.height.height),
                "height_sigma": float(t.height.sigma), "height_known": bool(t.height.known)}

    def _finish(self, t: Track, status: str = "deleted") -> None:
        self.finished.append(self._summary(t, status))

    def track_height(self, track_id: int) -> tuple[float, float, bool]:
        """(height m, sigma m, known) of a confirmed track, active or deleted; KeyError if unknown."""
        for t in self.tracks:
            if t.track_id == track_id and t.confirmed:
                return float(t.height.height), float(t.height.sigma), bool(t.height.known)
        for s in self.finished:
            if s["track_id"] == track_id:
                return s["height"], s["height_sigma"], s["height_known"]
        raise KeyError(track_id)

    def summaries(self) -> list[dict]:
        """Summaries of every confirmed track so far (deleted ones and the active ones), by id."""
        out = list(self.finished) + [self._summary(t, "active") for t in self.tracks if t.confirmed]
        return sorted(out, key=lambda s: s["track_id"])
