"""Algorithm 1 (seed 000): windows, one message per camera, obsolete dropped, future kept, ordering."""

from __future__ import annotations

import numpy as np
import pytest

from occpos.fuse.messages import CameraMessage
from occpos.fuse.sync import TimeSync


def msg(cam: str, frame: int, t: float) -> CameraMessage:
    return CameraMessage(cam, frame, t, [])


def test_two_cameras_with_offset_pair_frame_by_frame():
    fps = 10.0
    sync = TimeSync(eps=0.5 / fps)
    for k in range(20):
        sync.push(msg("a", k, k / fps))
        sync.push(msg("b", k, k / fps + 0.02))  # 20 ms clock offset < eps
    macros = sync.drain()
    assert len(macros) == 20
    for k, m in enumerate(macros):
        frames = {x.camera: x.frame for x in m.messages}
        assert frames == {"a": k, "b": k}
    assert sync.stats.total("obsolete") == 0
    assert sync.stats.discarded_fraction() == 0.0


def test_at_most_one_message_per_camera_and_future_kept():
    # seed 000 Fig. 3(b): MPKP_1^1 and MPKP_2^1 grouped, MPKP_2^2 left for the next window
    sync = TimeSync(eps=0.025, t_global=0.0, reference="seed")
    sync.push(msg("1", 1, 0.000))
    sync.push(msg("2", 1, 0.010))
    sync.push(msg("2", 2, 0.020))
    m = sync.step()
    assert sorted((x.camera, x.frame) for x in m.messages) == [("1", 1), ("2", 1)]
    assert sync.pending() == 1
    m2 = sync.step()
    assert [(x.camera, x.frame) for x in m2.messages] == [("2", 2)]


def test_seed_row_20_reference_update():
    sync = TimeSync(eps=0.05, t_global=0.0, reference="seed")
    sync.push(msg("a", 0, 0.00))
    sync.push(msg("b", 0, 0.03))
    sync.step()
    assert sync.t_global == pytest.approx(0.03 + 0.05)  # max(t~) + eps
    frame = TimeSync(eps=0.05, t_global=0.0)
    frame.push(msg("a", 0, 0.00))
    frame.push(msg("b", 0, 0.03))
    frame.step()
    assert frame.t_global == pytest.approx(0.015 + 0.1)  # mean(t~) + 2 eps


def test_late_and_obsolete_messages_are_dropped_and_counted():
    sync = TimeSync(eps=0.05, t_global=0.25)
    sync.push(msg("a", 5, 0.25))
    sync.push(msg("b", 4, 0.21))
    sync.push(msg("b", 5, 0.22))   # a second b message in the same window: stays queued
    m = sync.step()
    assert sorted((x.camera, x.frame) for x in m.messages) == [("a", 5), ("b", 4)]
    # next window [0.28, 0.38]: b@0.22 is now older than it (Algorithm 1 rows 12-13)
    assert not sync.push(msg("c", 1, 0.10))  # arrives already older than the window: late
    sync.push(msg("a", 6, 0.35))
    m = sync.step()
    assert [(x.camera, x.frame) for x in m.messages] == [("a", 6)]
    assert sync.stats.total("obsolete") == 1
    assert sync.stats.total("late") == 1
    assert sync.stats.discarded_fraction() == pytest.approx(2 / 5)


def test_duplicates_dropped_and_out_of_order_inserted_in_order():
    sync = TimeSync(eps=0.05)
    sync.push(msg("a", 2, 0.2))
    sync.push(msg("a", 0, 0.0))   # out of order: inserted before frame 2
    sync.push(msg("a", 1, 0.1))
    assert not sync.push(msg("a", 1, 0.1))  # duplicate (QoS 1 redelivery)
    assert sync.stats.total("duplicate") == 1
    assert sync.stats.total("out_of_order") == 2
    frames = [m.messages[0].frame for m in sync.drain()]
    assert frames == [0, 1, 2]


def test_complete_waits_for_every_live_camera():
    sync = TimeSync(eps=0.05)
    sync.add_camera("b")
    sync.push(msg("a", 0, 0.0))
    sync.push(msg("a", 1, 0.1))
    assert not sync.complete()           # b has sent nothing in or past the window yet
    assert sync.complete(live={"a"})     # b declared stale: no waiting
    sync.push(msg("b", 0, -0.2))         # older than the window: b may still send one inside it
    assert not sync.complete()
    sync.push(msg("b", 1, 0.01))         # inside: on an ordered stream b's oldest in-window message is here
    assert sync.complete()


def test_jitter_within_window_keeps_pairs_and_gap_is_skipped():
    rng = np.random.default_rng(1)
    fps = 10.0
    sync = TimeSync(eps=0.5 / fps)
    for k in range(50):
        t = k / fps if k < 25 else k / fps + 100.0  # a 100 s gap (camera restart) is jumped, not stepped
        for cam in ("a", "b", "c"):
            sync.push(msg(cam, k, t + rng.uniform(-0.01, 0.01)))
    macros = sync.drain()
    assert len(macros) == 50
    assert all(len(m.messages) == 3 for m in macros)
    assert sync.stats.empty_skipped >= 1


def test_queue_of_a_camera_far_ahead_is_bounded():
    from occpos.fuse.sync import MAX_QUEUE

    sync = TimeSync(eps=0.05)
    sync.push(msg("a", 0, 0.0))
    for k in range(MAX_QUEUE + 50):  # clock one hour ahead: never in a window, kept as "future"
        sync.push(msg("b", k, 3600.0 + k / 10))
    assert len(sync.queues["b"]) == MAX_QUEUE
    assert sync.stats.total("overflow") == 50


def test_restarted_node_is_a_new_session_not_duplicates():
    # a node restarts: frame numbers begin again at 0 while capture times go on (failed at 507f052: the first
    # 10 frames of the restarted node were dropped as duplicates)
    sync = TimeSync(eps=0.05)
    for k in range(10):
        assert sync.push(msg("a", k, k / 10))
    for k in range(10):
        assert sync.push(msg("a", k, 5.0 + k / 10)), k
    assert sync.stats.total("duplicate") == 0
    assert sync.stats.restarts == {"a": 1}
    assert [m.messages[0].time for m in sync.drain()] == pytest.approx(
        [k / 10 for k in range(10)] + [5.0 + k / 10 for k in range(10)])
    assert sync.stats.to_dict()["restarts"] == {"a": 1}


def test_replays_and_redeliveries_across_a_restart_are_still_duplicates():
    sync = TimeSync(eps=0.05)  # no step: nothing is 'late', only the duplicate rule can drop
    for k in range(5):
        sync.push(msg("a", k, k / 10))
    sync.push(msg("a", 0, 9.0))                  # restart
    sync.push(msg("a", 1, 9.1))
    assert not sync.push(msg("a", 0, 9.0))       # QoS 1 redelivery of the restart's first message
    assert not sync.push(msg("a", 3, 0.3))       # replay of a previous session's message
    assert not sync.push(msg("a", 1, 9.1))       # replay of the current session's
    assert not sync.push(msg("a", 4, 0.4))
    assert sync.stats.duplicate == {"a": 4}
    assert sync.stats.restarts == {"a": 1}
    assert sync.push(msg("a", 2, 9.2))           # the restarted node goes on
    sync.push(msg("a", 0, 20.0))                 # a second restart
    assert sync.stats.restarts == {"a": 2}
    assert sync.pending() == 5 + 3 + 1


def test_out_of_order_frames_are_not_restarts():
    sync = TimeSync(eps=0.05)
    for k, t in [(0, 0.0), (2, 0.2), (1, 0.1), (3, 0.3)]:  # frame 1 late: its time is behind the newest
        assert sync.push(msg("a", k, t))
    assert sync.stats.restarts == {}
    assert sync.stats.total("out_of_order") == 1
    assert sync.stats.total("duplicate") == 0


def test_restarted_nodes_frames_reordered_by_jitter_are_kept():
    sync = TimeSync(eps=0.05)
    for k in range(5):
        sync.push(msg("a", k, k / 10))
    assert sync.push(msg("a", 1, 9.1))       # the restarted node's frame 1 overtook its frame 0
    assert sync.push(msg("a", 0, 9.0))       # not a copy of the old frame 0 (other time): kept, in order
    assert sync.stats.restarts == {"a": 1} and sync.stats.total("duplicate") == 0
    assert not sync.push(msg("a", 0, 0.0))   # the old frame 0 replayed: still a duplicate
    assert [m.messages[0].time for m in sync.drain()][-2:] == [9.0, 9.1]
