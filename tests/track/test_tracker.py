"""Tracker life cycle and association on estimates built directly (no camera needed)."""

from __future__ import annotations

import numpy as np
import pytest
from track_helpers import make_estimate

from occpos.config import Config

DT = 0.1  # s, 10 fps


class FixedHeight:
    """Minimal height filter for tests not about height: the contract's attributes, a fixed default."""

    def __init__(self) -> None:
        self.height, self.sigma, self.known = 1.75, 0.08, False

    def update(self, measurement) -> None:
        pass


def make_tracker(**track):
    from occpos.track.tracker import Tracker

    cfg = Config()
    for k, v in track.items():
        setattr(cfg.track, k, v)
    return Tracker(cfg.track, cfg.height, height_factory=FixedHeight)


def run(tracker, frames):
    """frames: list of lists of estimates -> list of row lists."""
    return [tracker.step(i, i * DT, ests).rows for i, ests in enumerate(frames)]


def ids_near(rows, xy, tol=0.3):
    return [r.track_id for r in rows if np.hypot(r.x - xy[0], r.y - xy[1]) < tol]


def test_birth_after_n_hits_and_tentative_not_output():
    tr = make_tracker(birth_hits=3)
    out = run(tr, [[make_estimate([1.0, 1.0])] for _ in range(4)])
    assert [len(r) for r in out] == [0, 0, 1, 1]
    assert out[2][0].track_id == 1 and not out[2][0].predicted


def test_tentative_deleted_on_miss():
    tr = make_tracker(birth_hits=3)
    frames = [[make_estimate([1.0, 1.0])], [make_estimate([1.0, 1.0])], [], [make_estimate([1.0, 1.0])]]
    out = run(tr, frames)
    assert all(len(r) == 0 for r in out)
    assert len(tr.tracks) == 1 and not tr.tracks[0].confirmed and tr.tracks[0].hits == 1


def test_crossing_people_keep_their_ids():
    """Two people walk diagonally across each other at 1.2 m/s; ids follow the straight lines."""
    rng = np.random.default_rng(3)
    tr = make_tracker(birth_hits=2)
    n = 40
    frames = []
    truth = []
    for i in range(n):
        t = i * DT
        a = np.array([0.0 + 1.2 * t, 0.0 + 0.6 * t])
        b = np.array([4.8 - 1.2 * t, 0.0 + 0.6 * t])
        truth.append((a, b))
        frames.append([make_estimate(p + rng.normal(0, 0.03, 2), sigma=0.05) for p in (b, a)])
    out = run(tr, frames)
    id_a = ids_near(out[3], truth[3][0])
    id_b = ids_near(out[3], truth[3][1])
    assert len(id_a) == 1 and len(id_b) == 1 and id_a != id_b
    for i in range(3, n):
        assert ids_near(out[i], truth[i][0], 0.25) == id_a or np.linalg.norm(truth[i][0] - truth[i][1]) < 0.3
        assert ids_near(out[i], truth[i][1], 0.25) == id_b or np.linalg.norm(truth[i][0] - truth[i][1]) < 0.3
    assert ids_near(out[-1], truth[-1][0]) == id_a and ids_near(out[-1], truth[-1][1]) == id_b


def _walk_with_gap(gap_frames: int, n=40, start=10):
    frames = []
    for i in range(n):
        xy = np.array([1.0 + 1.0 * i * DT, 2.0])
        frames.append([] if start <= i < start + gap_frames else [make_estimate(xy)])
    return frames


def test_short_occlusion_keeps_id_and_flags_predicted_rows():
    tr = make_tracker(birth_hits=3, max_coast=2.0)
    out = run(tr, _walk_with_gap(10))  # 1.0 s gap < 2.0 s
    gap = out[10:20]
    assert all(len(r) == 1 and r[0].predicted for r in gap)
    assert all(r[0].track_id == 1 for r in gap)
    covs = [r[0].cov[0, 0] for r in gap]
    assert all(b > a for a, b in zip(covs[:-1], covs[1:], strict=True))  # uncertainty grows while coasting
    assert abs(gap[-1][0].x - (1.0 + 19 * DT)) < 0.2  # the prediction walks on at the track's speed
    after = out[20:]
    assert all(len(r) == 1 and r[0].track_id == 1 and not r[0].predicted for r in after)
    assert tr.summaries()[0]["predicted_rows"] == 10


def test_long_occlusion_deletes_the_track():
    tr = make_tracker(birth_hits=3, max_coast=0.5)
    out = run(tr, _walk_with_gap(15))  # 1.5 s gap > 0.5 s
    assert len(out[12]) == 1 and out[12][0].predicted
    assert out[17] == []
    assert tr.finished and tr.finished[0]["track_id"] == 1
    later = [r for rows in out[28:] for r in rows]  # re-born after birth_hits
    assert later and all(r.track_id == 2 for r in later)


def test_low_score_detection_matched_in_second_pass_but_never_starts_tracks():
    tr = make_tracker(birth_hits=2, low_score=0.1, high_score=0.5)
    frames = [[make_estimate([1.0 + 0.1 * i, 1.0], score=0.9)] for i in range(5)]
    frames += [[make_estimate([1.0 + 0.1 * i, 1.0], score=0.2)] for i in range(5, 10)]
    out = run(tr, frames)
    assert all(len(r) == 1 and not r[0].predicted and r[0].track_id == 1 for r in out[5:])
    tr2 = make_tracker(birth_hits=1, low_score=0.1, high_score=0.5)
    out2 = run(tr2, [[make_estimate([3.0, 3.0], score=0.2)] for _ in range(5)])
    assert all(r == [] for r in out2)
    tr3 = make_tracker(birth_hits=1, low_score=0.3, high_score=0.5)
    frames3 = [[make_estimate([1.0, 1.0], score=0.9)]] + [[make_estimate([1.0, 1.0], score=0.2)]] * 3
    assert all(r[0].predicted for r in run(tr3, frames3)[1:])  # below low_score: ignored


def test_gate_rejects_far_detection():
    tr = make_tracker(birth_hits=1, gate_metres=1.0)
    out = run(tr, [[make_estimate([1.0, 1.0])], [make_estimate([3.0, 1.0])]])
    ids = sorted(r.track_id for r in out[1])
    assert ids == [1, 2]  # old track coasts, the far detection is a new person
    assert [r.predicted for r in sorted(out[1], key=lambda r: r.track_id)] == [True, False]


def test_image_cost_breaks_a_floor_tie():
    """Two tracks at the same floor point (e.g. one person behind another): the keypoints decide."""
    from occpos.track.association import oks

    def kps(u0):
        k = np.zeros((17, 3))
        k[:, 0] = u0 + np.linspace(0, 40, 17)
        k[:, 1] = np.linspace(100, 260, 17)
        k[:, 2] = 0.9
        return k

    a, b = kps(100), kps(400)
    o = oks(np.stack([a, b]), np.stack([b, a]))
    assert o[0, 1] > 0.99 and o[0, 0] < 0.01
    tr = make_tracker(birth_hits=1, image_cost_weight=1.0)
    ids = tr.step(0, 0.0, [make_estimate([1.0, 1.0], keypoints=a), make_estimate([1.02, 1.0], keypoints=b)]).track_ids
    new = tr.step(1, DT, [make_estimate([1.02, 1.0], keypoints=b), make_estimate([1.0, 1.0], keypoints=a)]).track_ids
    assert new == [ids[1], ids[0]]


def test_speed_heading_state():
    tr = make_tracker(birth_hits=1, standing_speed=0.15)
    out = run(tr, [[make_estimate([0.0, 1.0 * i * DT], sigma=0.01)] for i in range(30)])
    r = out[-1][0]
    assert r.speed == pytest.approx(1.0, abs=0.1)
    assert r.heading == pytest.approx(np.pi / 2, abs=0.1)
    assert r.state == "moving"
    tr2 = make_tracker(birth_hits=1)
    out2 = run(tr2, [[make_estimate([2.0, 2.0], sigma=0.01)] for i in range(30)])
    assert out2[-1][0].state == "standing"


def test_reestimate_called_only_when_height_differs():
    calls = []

    class Known(FixedHeight):
        def __init__(self) -> None:
            super().__init__()
            self.height, self.known = 1.60, True

    from occpos.track.tracker import Tracker

    cfg = Config()
    cfg.track.birth_hits = 1
    tr = Tracker(cfg.track, cfg.height, height_factory=Known)

    def re(i, h, s):
        calls.append((i, h))
        return make_estimate([1.5, 1.0], height=h)

    res = tr.step(0, 0.0, [make_estimate([1.0, 1.0], height=1.75)], reestimate=re)
    assert calls == [(0, 1.60)] and res.estimates[0].height == 1.60  # a new track's height: re-estimated
    res = tr.step(1, DT, [make_estimate([1.0, 1.0], height=1.75)], reestimate=re)
    assert calls == [(0, 1.60)] * 2 and res.estimates[0].height == 1.60
    tr.step(2, 2 * DT, [make_estimate([1.0, 1.0], height=1.60)], reestimate=re)
    assert len(calls) == 2  # same height: no third estimate


def test_height_kept_per_track(tmp_path):
    from track_helpers import height_factory

    from occpos.track.tracker import Tracker

    cfg = Config()
    if height_factory(cfg.height) is None:
        pytest.skip("occpos.estimate.height not available yet")
    cfg.track.birth_hits = 1
    cfg.track.max_coast = 5.0
    tr = Tracker(cfg.track, cfg.height)
    rng = np.random.default_rng(0)
    for i in range(40):
        ests = [make_estimate([1.0, 1.0], height_measurement=1.62 + rng.normal(0, 0.005)),
                make_estimate([4.0, 1.0], height_measurement=1.91 + rng.normal(0, 0.005))]
        if 20 <= i < 30:
            ests = ests[1:]  # person 1 hidden for 1 s
        rows = tr.step(i, i * DT, ests).rows
    by_id = {r.track_id: r for r in rows}
    assert set(by_id) == {1, 2}
    assert by_id[1].height_known and by_id[1].height == pytest.approx(1.62, abs=0.01)
    assert by_id[2].height_known and by_id[2].height == pytest.approx(1.91, abs=0.01)
    assert tr.track_height(1)[0] == pytest.approx(1.62, abs=0.01)


def test_coasting_track_leaving_the_view_is_deleted():
    from occpos.track.tracker import Tracker

    cfg = Config()
    cfg.track.birth_hits = 1
    cfg.track.max_coast = 5.0
    tr = Tracker(cfg.track, cfg.height, height_factory=FixedHeight, in_view=lambda xy: xy[:, 0] < 3.0)
    frames = [[make_estimate([1.0 + 1.0 * i * DT, 1.0], sigma=0.01)] if i < 15 else [] for i in range(30)]
    out = run(tr, frames)  # last detection at x = 2.4 m; the prediction crosses x = 3 m near frame 20
    coast = [i for i in range(15, 30) if out[i]]
    assert coast and all(out[i][0].predicted for i in coast)
    assert 18 <= len(coast) + 15 <= 22 and tr.finished[0]["status"] == "left view"


def test_track_confirmed_with_the_velocity_of_its_tentative_hits():
    """People entering at 1.5 m/s: tentative hits are filtered, so the confirmed track already moves (a track
    born with v = 0 and a tight velocity prior lags ~1.5 m/s behind at confirmation)."""
    verr, perr = [], []
    for seed in range(40):
        rng = np.random.default_rng(seed)
        tr = make_tracker(birth_hits=3)
        v = rng.normal(0, 1, 2)
        v *= 1.5 / np.linalg.norm(v)
        p0 = rng.uniform(0, 5, 2)
        rows = run(tr, [[make_estimate(p0 + v * i * DT + rng.normal(0, 0.05, 2))] for i in range(3)])[-1]
        assert len(rows) == 1
        verr.append(np.hypot(rows[0].vx - v[0], rows[0].vy - v[1]))
        perr.append(np.hypot(rows[0].x - (p0[0] + v[0] * 2 * DT), rows[0].y - (p0[1] + v[1] * 2 * DT)))
    assert np.mean(verr) < 0.6 and np.mean(perr) < 0.08


def test_measured_but_not_yet_known_height_is_used_for_reestimates():
    """Three height measurements (HeightFilter window 15: not 'known' yet) already move the track's height off
    the default, and the tracker re-estimates the detection with it; output rows still say height_known False."""
    from occpos.estimate.height import HeightFilter
    from occpos.track.tracker import Tracker

    cfg = Config()
    cfg.track.birth_hits = 1
    tr = Tracker(cfg.track, cfg.height, height_factory=lambda: HeightFilter(cfg.height))
    calls = []

    def re(i, h, s):
        calls.append((h, s))
        return make_estimate([1.0, 1.0], height=h)

    rows = []
    for k in range(4):
        rows = tr.step(k, k * DT, [make_estimate([1.0, 1.0], height=1.75, height_measurement=1.90)],
                       reestimate=re).rows
    assert calls and all(h > 1.85 and s < cfg.height.default_sigma for h, s in calls)
    assert rows[0].height > 1.85 and not rows[0].height_known


def _turning_walker(tracker, frames=15):
    """A person walking +x at 1 m/s for ``frames`` frames (precise detections): the track is confirmed."""
    for i in range(frames):
        tracker.step(i, i * DT, [make_estimate([0.1 * i, 0.0], sigma=0.03)])
    return frames


def _turn_with_a_vague_detection(tracker):
    """The frame of the bench scene's duplicate track (4 fused cameras, t = 13.2 s): the person turns, so their
    precise detection lies 0.35 m off the prediction (~2.7 sigma), while a vague detection (a long viewing ray:
    sd 0.03 x 1.9 m) of someone else lies on that side, nearer in Mahalanobis terms only because it is vague."""
    i = _turning_walker(tracker)
    pred = np.array([0.1 * i, 0.0])
    precise = make_estimate(pred + [-0.10, 0.335], sigma=0.03)
    c, s = np.cos(np.pi / 3), np.sin(np.pi / 3)
    R = np.array([[c, -s], [s, c]])
    vague = make_estimate(pred + [0.25, 0.45], sigma=0.03)
    vague.cov = R @ np.diag([1.9 ** 2, 0.03 ** 2]) @ R.T
    ids = tracker.step(i, i * DT, [precise, vague]).track_ids
    return {d: t for d, t in enumerate(ids) if t >= 0}


def test_vague_detection_does_not_take_a_track_from_its_precise_detection():
    old = _turn_with_a_vague_detection(make_tracker(image_cost_weight=0.0))
    assert old[1] == 1 and old[0] == 0  # weak_sigma off: the track takes the vague one, the person a new track
    tr = make_tracker(image_cost_weight=0.0, weak_sigma=0.3)
    new = _turn_with_a_vague_detection(tr)
    assert new[0] == 1                   # the confirmed track keeps its person
    assert 1 not in new                  # the vague detection starts no track
    assert len(tr.tracks) == 1


def test_vague_detection_still_updates_a_track_that_has_no_precise_one():
    tr = make_tracker(image_cost_weight=0.0, weak_sigma=0.3)
    i = _turning_walker(tr)
    vague = make_estimate([0.1 * i, 0.05], sigma=0.03)
    vague.cov = np.diag([1.9 ** 2, 0.03 ** 2])
    res = tr.step(i, i * DT, [vague])
    assert len(res.rows) == 1 and not res.rows[0].predicted and res.track_ids == [1]


def test_confirmed_first_keeps_the_established_track():
    """A detection between a confirmed track and a nearer tentative one: with ``confirmed_first`` the confirmed
    track takes it (ByteTrack's order), otherwise the Hungarian gives it to the tentative one."""
    def play(**kw):
        tr = make_tracker(image_cost_weight=0.0, birth_hits=3, **kw)
        for i in range(10):
            tr.step(i, i * DT, [make_estimate([0.0, 0.0], sigma=0.03)])
        tr.step(10, 1.0, [make_estimate([0.0, 0.0], sigma=0.03), make_estimate([0.45, 0.0], sigma=0.03)])
        return tr.step(11, 1.1, [make_estimate([0.32, 0.0], sigma=0.03)]).track_ids
    assert play()[0] == 0                       # taken by the tentative track (id 0)
    assert play(confirmed_first=True)[0] == 1   # taken by the confirmed track 1


def test_miss_evidence_ends_a_coasting_track_and_an_update_resets_it():
    """``miss_evidence`` (the fused tracker's negative evidence): the per-frame miss probabilities at a coasting
    track's position multiply up; below ``min_existence`` the track ends ("not seen"); an update resets it."""
    tr = make_tracker(image_cost_weight=0.0, max_coast=2.0)
    tr.min_existence = 0.001                        # 0.3^5 = 0.0024, 0.3^6 = 0.0007: the 6th coasting frame

    def miss(xy):
        return np.full(len(xy), 0.3)
    for i in range(5):
        tr.step(i, i * DT, [make_estimate([0.0, 0.0])], miss_evidence=miss)
    for i in range(5, 10):                           # 5 misses, then seen again: reset
        tr.step(i, i * DT, [], miss_evidence=miss)
    assert len(tr.tracks) == 1 and tr.tracks[0].existence < 0.01
    tr.step(10, 1.0, [make_estimate([0.0, 0.0])], miss_evidence=miss)
    assert tr.tracks[0].existence == 1.0
    alive = [len(tr.step(i, i * DT, [], miss_evidence=miss).rows) for i in range(11, 18)]
    assert alive == [1, 1, 1, 1, 1, 0, 0]
    assert tr.summaries()[0]["status"] == "not seen"
    plain = make_tracker(image_cost_weight=0.0, max_coast=2.0)  # no evidence: coasts for max_coast
    for i in range(5):
        plain.step(i, i * DT, [make_estimate([0.0, 0.0])])
    assert all(len(plain.step(i, i * DT, []).rows) == 1 for i in range(5, 20))


def test_slow_error_is_added_to_rows_not_averaged():
    """An estimate's slow part (cov_slow) and track.slow_sigma_floor are added to every row's covariance and are
    not averaged down by the filter: after many updates the row covariance stays above them."""
    def last_row(**track):
        tr = make_tracker(birth_hits=1, **track)
        rows = []
        for i in range(50):
            e = make_estimate([1.0, 1.0], sigma=0.05)
            e.cov_slow = np.eye(2) * 0.03 ** 2
            rows = tr.step(i, i * DT, [e]).rows
        return rows[0].cov
    plain, floored = last_row(), last_row(slow_sigma_floor=0.1)
    fast = 0.05 ** 2 - 0.03 ** 2                        # one estimate's frame-to-frame variance
    assert 0.03 ** 2 < plain[0, 0] < 0.03 ** 2 + 0.7 * fast  # the slow part kept whole, the fast part filtered down
    np.testing.assert_allclose(floored - plain, np.eye(2) * 0.01, atol=1e-12)


def test_birth_position_is_at_the_new_tracks_height():
    """A detection estimated at the default height whose own height measurement gives the new track another height
    is re-estimated at it before the track starts: the filter never sees the jump between the default-height
    position and the next ones (which the hint puts at the track's height) as velocity."""
    from occpos.estimate.height import HeightFilter
    from occpos.track.tracker import Tracker

    cfg = Config()
    tr = Tracker(cfg.track, cfg.height, height_factory=lambda: HeightFilter(cfg.height))

    def re(i, h, s):  # the estimator's answer at the person's height: 0.4 m nearer the camera, as on PETS
        return make_estimate([1.0, 1.0], height=h)

    first = make_estimate([1.4, 1.0], height=1.75, height_measurement=1.59)
    res = tr.step(0, 0.0, [first], reestimate=re)
    assert res.estimates[0].height == pytest.approx(tr.tracks[0].height.height)
    assert res.estimates[0].height < 1.7
    assert tr.state(tr.tracks[0])[0][0] == pytest.approx(1.0)
    for k in (1, 2):
        tr.step(k, k * DT, [make_estimate([1.0, 1.0], height=1.59, height_measurement=1.59)], reestimate=re)
    x, _ = tr.state(tr.tracks[0])
    assert tr.tracks[0].confirmed and np.hypot(x[2], x[3]) < 0.05  # standing still: no spurious velocity


def _known_height_track():
    """A confirmed track of a standing person at (1, 1) m, estimated at its own height (the stage's hint); no
    recovery pass (it would take the detection on its own)."""
    tr = make_tracker(birth_hits=3, recover=False)
    for k in range(10):
        e = make_estimate([1.0, 1.0], sigma=0.04)
        e.height_known = True
        tr.step(k, k * DT, [e])
    return tr


@pytest.mark.parametrize(("slow_sd", "same_track"), [(0.0, False), (0.15, True)])
def test_default_height_detection_is_gated_with_its_height_error(slow_sd, same_track):
    """A detection whose height hint failed was estimated at the default height: it lies dH dxy/dH along the ray
    from its track, which its slow part (the population height spread along the ray) carries, so the gate adds it.
    Without a slow part the same offset (0.45 m) is outside the gate and starts a new track."""
    from occpos.estimate.records import PersonEstimate

    tr = _known_height_track()
    cov_slow = np.diag([slow_sd ** 2, 1e-4])
    e = PersonEstimate(xy=np.array([1.45, 1.0]), cov=np.eye(2) * 0.04 ** 2 + cov_slow, keypoints=np.zeros((17, 3)),
                       score=0.9, n_used=12, height=1.75, frame=10, time=10 * DT, cov_slow=cov_slow)
    res = tr.step(10, 10 * DT, [e])
    assert (res.track_ids[0] == 1) is same_track


@pytest.mark.parametrize("recover", [True, False])
def test_lost_track_recovers_its_person_near_where_it_was_last_seen(recover):
    """A person walking +x at 1 m/s whose detections jump 0.45 m back at frame 12 and stay there (a video that
    dropped frames; an abrupt stop): the prediction runs on, the detection is outside its gate, but near where the
    track was last seen. With the recovery pass the track keeps its person; without it the person starts a second
    track while the first coasts on."""
    tr = make_tracker(birth_hits=3, recover=recover)
    ids = set()
    for i in range(30):
        x = 0.1 * i if i < 12 else 0.65
        res = tr.step(i, i * DT, [make_estimate([x, 0.0], sigma=0.03)])
        ids |= {r.track_id for r in res.rows}
    assert (ids == {1}) is recover
    assert len([t for t in tr.tracks if t.confirmed]) == (1 if recover else 2)
