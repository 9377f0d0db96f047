"""Simulator invariants: exact projections without noise, occlusion, determinism, gait, turning, visits."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from occpos.simulate import run_scene, write_result
from occpos.simulate.occlusion import occluded

REPO = Path(__file__).resolve().parents[2]
ZERO = {"pixel_sigma": 0.0, "conf_sigma": 0.0, "miss_keypoint": 0.0, "miss_person": 0.0,
        "back_conf_factor": 1.0, "min_visible": 1, "convention": "anatomical"}
EXACT = {"bias_sigma": 0.0}   # population: no slow keypoint bias (the detector reports the anatomical points)


def thesis_cam() -> dict:
    return {"file": str(REPO / "calib" / "thesis_irl_cam.yaml")}


def scene(**over) -> dict:
    d = {"fps": 10.0, "frames": 40, "cameras": [thesis_cam()], "detector": dict(ZERO), "population": dict(EXACT),
         "people": [{"id": 7, "height": 1.8, "start": [5.0, 3.0], "heading": 90,
                     "path": [{"to": [5.0, 7.0], "speed": 1.2}]}]}
    d.update(over)
    return d


def test_zero_noise_gives_exact_projections():
    """Without pixel noise the keypoints are the projections of the reported points (anatomical + the yolo
    convention's offset + the slow bias); with the anatomical convention and no bias those are the anatomy."""
    res = run_scene(scene(detector=dict(ZERO, convention="yolo"), population={}))
    assert not np.allclose(res.reported, res.world)
    exact = run_scene(scene())
    np.testing.assert_allclose(exact.reported, exact.world)
    cam = res.cameras["irl"]
    assert len(res.frames["irl"]) == 40
    for fk in res.frames["irl"]:
        assert len(fk.people) == 1
        kp = fk.people[0].keypoints
        truth = cam.project(res.reported[0, fk.frame])
        np.testing.assert_allclose(kp[:, :2], truth, atol=1e-9)
        np.testing.assert_allclose(kp[:, 2], 0.85)          # conf_mean, no spread
        assert fk.people[0].extra["truth_id"] == 7


def test_truth_and_body_heights():
    res = run_scene(scene())
    assert [r["frame"] for r in res.truth] == list(range(40))
    # walking 4 m along +y from (5, 3) at a mean 1.2 m/s (T = 3.33 s), from rest to rest with the simulator's
    # acceleration A: trapezoid with cruise speed v from d = v T - v^2 / A; the person then stands at y = 7
    from occpos.simulate.paths import ACCEL

    T, d, A = 4.0 / 1.2, 4.0, ACCEL
    v = (T - np.sqrt(T ** 2 - 4.0 * d / A)) * A / 2.0
    tr = v / A
    t = np.arange(40) / 10.0
    s = np.where(t < tr, 0.5 * A * t ** 2, np.where(t <= T - tr, v * (t - tr / 2),
                                                      d - 0.5 * A * np.clip(T - t, 0, None) ** 2))
    np.testing.assert_allclose([r["y"] for r in res.truth], 3.0 + np.where(t >= T, d, s), atol=1e-9)
    assert np.max(np.diff([r["y"] for r in res.truth])) <= v / 10.0 + 1e-9   # never faster than v
    z = res.world[0, 0, :, 2]
    assert z[1] > z[5] > z[11] > z[13] > z[15] > 0  # eyes > shoulders > hips > knees > ankles


def test_occluder_hides_exactly_the_blocked_keypoints():
    box = {"box": {"min": [4.0, 4.0, 0.0], "max": [4.4, 6.0, 0.9]}}
    res = run_scene(scene(occluders=[box], frames=60))
    cam = res.cameras["irl"]
    hidden = res.hidden["irl"][0]
    from occpos.simulate.scene import parse_scene

    occ = parse_scene(scene(occluders=[box])).occluders
    expect = occluded(cam.center, res.world[0], occ)
    np.testing.assert_array_equal(hidden, expect)
    assert hidden.any() and not hidden.all()
    assert not hidden[:, :5].any()               # a 0.9 m box never hides the head
    for fk in res.frames["irl"]:
        c = fk.people[0].keypoints[:, 2]
        np.testing.assert_array_equal(c == 0, hidden[fk.frame])


def test_invented_ankle_near_the_occluder_edge():
    box = {"box": {"min": [4.0, 4.0, 0.0], "max": [4.4, 6.0, 0.9]}}
    det = dict(ZERO, invented_ankle=1.0, invented_conf=[0.2, 0.3])
    res = run_scene(scene(occluders=[box], frames=60, detector=det))
    n = 0
    for fk in res.frames["irl"]:
        h = res.hidden["irl"][0, fk.frame]
        kp = fk.people[0].keypoints
        for k in (15, 16):
            if h[k] and kp[k, 2] > 0:
                n += 1
                assert 0.2 <= kp[k, 2] <= 0.3
                true_ankle = res.cameras["irl"].project(res.world[0, fk.frame, k])[0]
                assert kp[k, 1] < true_ankle[1]   # reported above (smaller v than) the hidden true ankle
    assert n > 0


def test_keypoints_outside_the_image_are_dropped():
    # walk out of the image on the far left (x < 2.5 m is outside for y = 1..10, measured on the camera)
    res = run_scene(scene(people=[{"id": 1, "start": [5.0, 5.0], "path": [{"to": [5.0, -3.0], "speed": 2.0}]}]))
    cam = res.cameras["irl"]
    saw_partial = False
    for fk in res.frames["irl"]:
        for p in fk.people:
            inside = cam.in_image(cam.project(res.world[0, fk.frame]))
            np.testing.assert_array_equal(p.keypoints[:, 2] > 0, inside)
            saw_partial |= bool((~inside).any() and inside.any())
    assert saw_partial


def test_same_seed_same_files_different_seed_differs(tmp_path):
    sc = REPO / "scenes" / "crossing.yaml"
    for name, seed in (("a", 1), ("b", 1), ("c", 2)):
        r = run_scene(sc, seed=seed)
        write_result(r, tmp_path / name)
    a = (tmp_path / "a" / "irl.jsonl").read_bytes()
    assert a == (tmp_path / "b" / "irl.jsonl").read_bytes()
    assert a != (tmp_path / "c" / "irl.jsonl").read_bytes()
    assert (tmp_path / "a" / "truth.csv").read_bytes() == (tmp_path / "c" / "truth.csv").read_bytes()


def test_gait_alternates_ankles_with_the_stride():
    stride = 1.2
    res = run_scene(scene(fps=100.0, frames=300, people=[{"id": 1, "start": [5.0, 2.0], "heading": 90,
                                                          "stride": stride,
                                                          "path": [{"to": [5.0, 9.0], "speed": 1.0}]}]))
    w = res.world[0]
    fwd = np.array([0.0, 1.0])
    diff = (w[:, 15, :2] - w[:, 16, :2]) @ fwd               # left minus right ankle, along the heading
    assert np.max(np.abs(diff)) == pytest.approx(2 * stride / 4, rel=0.02)  # +-stride/4 each foot
    # sign changes every half stride of walked distance (0.6 m)
    a, b = diff[:-1], diff[1:]
    changes = np.nonzero(((a > 0) & (b <= 0)) | ((a < 0) & (b >= 0)))[0]
    walked = res.xy[0, :, 1] - 2.0
    np.testing.assert_allclose(np.diff(walked[changes]), stride / 2, atol=0.012)
    # wrists swing opposite to the ankle of the same side
    wdiff = (w[:, 9, :2] - w[:, 10, :2]) @ fwd
    assert np.corrcoef(diff, wdiff)[0, 1] < -0.9


def test_turn_on_the_spot_and_visits():
    d = scene(frames=100, landmarks=[{"id": "A", "x": 5.0, "y": 3.0}],
              people=[{"id": 1, "start": [5.0, 3.0], "heading": 0,
                       "path": [{"visit": "A", "pause": 8.0, "turn": 360}, {"to": [5.0, 6.0]}]}])
    res = run_scene(d)
    assert res.visits == [{"landmark": "A", "start_frame": 0, "end_frame": 80, "id": 1}]
    h = res.heading[0, :80]
    np.testing.assert_allclose(h, 2 * math.pi * np.arange(80) / 80)   # 360 deg over 8 s = 80 frames
    np.testing.assert_allclose(res.xy[0, :81], [[5.0, 3.0]] * 81)
    # shoulders rotate: the left shoulder points along +y at a quarter turn (frame 20)
    ls = res.world[0, 20, 5, :2] - res.xy[0, 20]
    assert ls[0] == pytest.approx(-np.linalg.norm(ls), abs=0.03)  # heading 90 deg -> left is -x


def test_noise_scales_with_pixel_height():
    det = {"pixel_sigma": 0.02, "conf_sigma": 0.0, "miss_keypoint": 0.0, "miss_person": 0.0,
           "convention": "anatomical"}
    near = run_scene(scene(frames=200, detector=det, people=[{"id": 1, "start": [3.5, 5.0]}]), seed=3)
    far = run_scene(scene(frames=200, detector=det, people=[{"id": 1, "start": [8.0, 5.0]}]), seed=3)

    def spread(res):
        cam = res.cameras["irl"]
        kp = np.stack([fk.people[0].keypoints[11, :2] for fk in res.frames["irl"]])
        return float(np.std(kp - cam.project(res.world[0, 0, 11])[0]))

    def pixel_height(res):
        cam = res.cameras["irl"]
        x, y = res.xy[0, 0]
        uv = cam.project(np.array([[x, y, 0.0], [x, y, 1.8]]))
        return float(np.linalg.norm(uv[0] - uv[1]))

    # sigma = pixel_sigma * type_scale * pixel height: the spread ratio follows the pixel-height ratio
    ratio = pixel_height(near) / pixel_height(far)
    assert ratio > 1.2
    assert spread(near) / spread(far) == pytest.approx(ratio, rel=0.15)


def test_false_positives_drops_and_jitter():
    det = dict(ZERO, false_positives=0.5, frame_drop=0.2, time_jitter=0.01)
    res = run_scene(scene(frames=200, detector=det, floor_area=[4, 2, 7, 9]))
    fl = res.frames["irl"]
    assert 130 < len(fl) < 190                     # ~20 % of 200 frames dropped
    ghosts = sum(1 for fk in fl for p in fk.people if p.extra["truth_id"] == -1)
    assert 40 < ghosts                             # ~0.5 per kept frame, minus those out of view
    dt = np.array([fk.time - fk.frame / 10.0 for fk in fl])
    assert 0.005 < dt.std() < 0.02


def test_speed_ten_people_four_cameras_thousand_frames():
    """Issue 5: 10 people x 4 cameras x 1000 frames in seconds (vectorised); measured ~3 s here (2 cores)."""
    import time

    import yaml

    d = yaml.safe_load((REPO / "scenes" / "wildtrack_multicam.yaml").read_text())
    d["cameras"] = d["cameras"][:4]
    d.pop("duration")
    d["frames"] = 1000
    for p in d["people"]:
        p["leave"] = False
    t0 = time.perf_counter()
    res = run_scene(d)
    dt = time.perf_counter() - t0
    assert res.present.sum() == 10 * 1000 - sum(int(round(p["appear"] * 10)) for p in d["people"])
    assert sum(len(fk.people) for fl in res.frames.values() for fk in fl) > 10000
    assert dt < 20.0, f"simulation took {dt:.1f} s"


def test_walks_start_and_stop_with_bounded_acceleration():
    """No speed jump between frames (a person cannot go from standing to walking speed in 0.1 s); the visit
    timing of the path is unchanged by the ramps."""
    from occpos.simulate.paths import ACCEL

    d = scene(fps=50.0, frames=600, landmarks=[{"id": "A", "x": 5.0, "y": 6.0}],
              people=[{"id": 1, "start": [5.0, 2.0], "heading": 90, "speed": 1.0,
                       "path": [{"pause": 1.0}, {"visit": "A", "pause": 2.0}, {"to": [5.0, 2.0]}]}])
    res = run_scene(d)
    y = res.xy[0, :, 1]
    speed = np.abs(np.diff(y)) * 50.0
    accel = np.abs(np.diff(speed)) * 50.0
    assert speed.max() > 1.0                           # cruise above the mean speed to keep the timing
    assert accel.max() <= ACCEL * 1.05 + 1e-6
    assert res.visits[0]["start_frame"] == 250 and res.visits[0]["end_frame"] == 350  # 1 s + 4 m / 1 m/s


@pytest.mark.parametrize(("convention", "body"), [("yolo", "yolo"), ("openpose", "coco"), ("anatomical", "coco")])
def test_keypoints_record_the_detector_convention(tmp_path, convention, body):
    """The keypoints JSONL names the simulated detector ('model'), so the estimator's ``auto`` default body is the
    one of the convention simulated (a YOLO-like detector gets the yolo body and its box cue), as for the bundled
    pose model's own output."""
    import json

    from occpos.estimate.body import default_convention

    write_result(run_scene(scene(frames=3, detector=dict(ZERO, convention=convention))), tmp_path)
    lines = (tmp_path / "irl.jsonl").read_text().splitlines()
    assert {json.loads(x)["model"] for x in lines} == {f"occpos-simulate-{convention}"}
    assert default_convention(tmp_path / "irl.jsonl") == body
