"""Track pipeline: a person's own height is used once known, without estimating twice per frame."""

from __future__ import annotations

import numpy as np
from synth import write_walk

from occpos.config import Config
from occpos.pose.keypoints import read_keypoints
from occpos.track.pipeline import TrackPipeline


def _run(camera, kp_path, method="wmean"):
    pipe = TrackPipeline(camera, None, Config(), method=method)
    res = [pipe.process(fk) for fk in read_keypoints(kp_path)]
    return pipe, res


def test_track_height_used_and_estimated_once(tmp_path, thesis_camera):
    kp = tmp_path / "kp.jsonl"
    truth = write_walk(kp, thesis_camera, n_frames=60, people=[((3.0, 4.5), (0.7, 0.2), 1.92)])
    tr = {f: (x, y) for f, _, x, y in truth}
    pipe, res = _run(thesis_camera, kp)
    h, sigma, known = pipe.tracker.track_height(1)
    assert known and abs(h - 1.92) < 0.03
    late = [r for r in res if r.frame >= 40]
    assert all(abs(r.estimates[0].height - h) < 0.01 for r in late)  # estimated with the track's height
    # the height hint makes the first estimate right: re-estimates only around the moment the height is learnt
    assert pipe.n_reestimates <= 5, pipe.n_reestimates
    assert pipe.n_estimates == 60 + pipe.n_reestimates
    err_late = np.mean([np.hypot(r.rows[0].x - tr[r.frame][0], r.rows[0].y - tr[r.frame][1]) for r in late])
    # the same walk estimated with the 1.75 m default only (height filter never accepts)
    cfg = Config()
    cfg.height.max_std = 1e-9
    pipe2 = TrackPipeline(thesis_camera, None, cfg)
    res2 = [pipe2.process(fk) for fk in read_keypoints(kp)]
    err_default = np.mean([np.hypot(r.rows[0].x - tr[r.frame][0], r.rows[0].y - tr[r.frame][1])
                           for r in res2 if r.frame >= 40])
    assert err_late < err_default, (err_late, err_default)


def test_box_method_never_reestimates(tmp_path, thesis_camera):
    kp = tmp_path / "kp.jsonl"
    write_walk(kp, thesis_camera, n_frames=30)
    pipe, res = _run(thesis_camera, kp, method="box")
    assert pipe.n_reestimates == 0
    assert {r.method for x in res for r in x.rows} == {"box"}
    assert len(pipe.tracker.summaries()) == 2
