"""Annotated frames: the estimate is drawn where the camera sees it; MJPG video readable frame by frame."""

from __future__ import annotations

import numpy as np

from occpos.config import Config
from occpos.pose.keypoints import FrameKeypoints, Person
from occpos.viz.labels import text_size
from occpos.viz.overlay import (
    GREY,
    LEGEND,
    PALETTE,
    VideoAnnotator,
    annotate,
    ellipse_points,
    legend_lines,
    track_colour,
    track_text,
)


def _person(camera, xy, height=1.75):
    from occpos.estimate.body import BodyModel

    ratios = BodyModel.default().ratios
    pts = np.c_[np.tile(xy, (17, 1)), ratios * height]
    pts[5::2, 1] += 0.2
    pts[6::2, 1] -= 0.2
    uv = camera.project(pts)
    return Person(np.c_[uv, np.full(17, 0.9)], 0.9)


def test_annotate_draws_track_at_projected_estimate(thesis_camera):
    from occpos.track.stage import CameraStage

    cfg = Config()
    cfg.track.birth_hits = 1
    pipe = CameraStage(thesis_camera, None, cfg)
    fk = FrameKeypoints(0, 0.0, 1920, 1080, [_person(thesis_camera, [5.0, 5.5])])
    res = pipe.process(fk)
    assert res.track_ids == [1]
    img = annotate(np.zeros((1080, 1920, 3), np.uint8), thesis_camera, res)
    uv = thesis_camera.project(np.r_[res.estimates[0].xy, 0.0])[0]
    u, v = int(round(uv[0])), int(round(uv[1]))
    patch = img[v - 3:v + 4, u - 3:u + 4].reshape(-1, 3).astype(int)
    assert np.any(np.all(np.abs(patch - np.array(track_colour(1))) < 20, axis=1))
    assert img[500:, :].any() and not img[900:1050, :200].any()  # below: the legend line


def test_ellipse_points_two_sigma():
    pts = ellipse_points([1.0, 2.0], np.diag([0.04, 0.01]), n_sigma=2.0, n=8)
    assert np.allclose(np.abs(pts - [1.0, 2.0]).max(axis=0), [0.4, 0.2])


def test_video_annotator_mjpg(tmp_path):
    import cv2

    p = tmp_path / "a.avi"
    with VideoAnnotator(p, 10.0, (64, 48)) as v:
        for i in range(3):
            v.write(np.full((48, 64, 3), 40 * i, np.uint8))
    cap = cv2.VideoCapture(str(p))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 3


def _lab(bgr) -> np.ndarray:
    import cv2

    return cv2.cvtColor(np.asarray(bgr, np.float32).reshape(-1, 1, 3) / 255.0, cv2.COLOR_BGR2Lab).reshape(-1, 3)


def test_palette_has_no_grey_and_no_near_equal_colours():
    """CIE76 distances in CIELAB: every palette colour is saturated and far from the grey of unconfirmed
    detections, and ids less than len(PALETTE) apart (nearby ids) get clearly different colours."""
    lab = _lab(PALETTE)
    assert np.hypot(lab[:, 1], lab[:, 2]).min() >= 35            # chroma: nothing greyish
    assert np.linalg.norm(lab - _lab([GREY]), axis=1).min() >= 35
    d = np.linalg.norm(lab[:, None] - lab[None], axis=2)
    assert d[~np.eye(len(lab), dtype=bool)].min() >= 35
    ids = np.arange(1, 60)
    near = np.abs(ids[:, None] - ids[None]) < len(PALETTE)
    cols = _lab([track_colour(int(i)) for i in ids])
    dist = np.linalg.norm(cols[:, None] - cols[None], axis=2)
    assert dist[near & ~np.eye(len(ids), dtype=bool)].min() >= 35
    assert track_colour(0) == GREY and track_colour(-1) == GREY


def _one_track(thesis_camera, xy=(5.0, 5.5)):
    from occpos.track.stage import CameraStage

    cfg = Config()
    cfg.track.birth_hits = 1
    stage = CameraStage(thesis_camera, None, cfg)
    return stage.process(FrameKeypoints(0, 0.0, 1920, 1080, [_person(thesis_camera, list(xy))]))


def test_two_sigma_ring_is_wider_than_the_dot(thesis_camera):
    """Even for a tiny covariance the ring is drawn a few pixels outside the 5 px dot."""
    res = _one_track(thesis_camera)
    res.estimates[0].cov = np.diag([1e-8, 1e-8])  # sub-pixel ellipse
    img = annotate(np.zeros((1080, 1920, 3), np.uint8), thesis_camera, res)
    c = thesis_camera.project(np.r_[res.estimates[0].xy, res.estimates[0].z])[0]
    v, u = np.mgrid[-25:26, -25:26]
    patch = img[int(round(c[1])) - 25:int(round(c[1])) + 26, int(round(c[0])) - 25:int(round(c[0])) + 26]
    colour = np.array(track_colour(1))
    hit = np.all(np.abs(patch.astype(int) - colour) < 40, axis=2)
    r = np.hypot(u, v)[hit]
    assert r.max() >= 5 + 3, r.max()          # ring pixels beyond the dot's radius + 3 px
    assert np.any((r > 7) & (r < 11))         # and all around it, not a stray line
    angles = np.degrees(np.arctan2(v[hit][r > 7], u[hit][r > 7]))
    assert np.ptp(angles) > 300


def test_label_says_position_and_speed(thesis_camera):
    res = _one_track(thesis_camera)
    row = res.rows[0]
    text = track_text(1, row)
    assert text == f"1  {row.x:.1f}, {row.y:.1f} m  {row.speed:.1f} m/s"
    assert track_text(4, row, coasting=True).startswith("4?  ") and track_text(2, None) == "2"


def test_floor_lines_are_faint(thesis_camera):
    """The keypoint-to-floor lines are blended: no pixel far from the person's body shows the full track colour."""
    res = _one_track(thesis_camera)
    est = res.estimates[0]
    est.keypoints = est.keypoints.copy()
    est.floor_points = np.asarray(est.floor_points, float).copy()
    est.floor_points[0] = est.xy + [0.0, 1.2]   # the nose's floor point far to the side: its line stands alone
    img = annotate(np.zeros((1080, 1920, 3), np.uint8), thesis_camera, res)
    a = est.keypoints[0, :2]
    b = thesis_camera.project(np.r_[est.floor_points[0], 0.0])[0]
    colour = np.array(track_colour(1), float)
    mid = np.round(a + 0.8 * (b - a)).astype(int)
    patch = img[mid[1] - 2:mid[1] + 3, mid[0] - 2:mid[0] + 3].reshape(-1, 3).astype(float)
    level = (patch @ colour) / (colour @ colour)   # share of the track colour in each pixel
    assert 0.1 < level.max() < 0.5, level.max()


def test_legend_line_at_the_bottom(thesis_camera):
    res = _one_track(thesis_camera)
    img = annotate(np.zeros((1080, 1920, 3), np.uint8), thesis_camera, res)
    assert (img[1055:1078, 8:400] == 255).all(axis=2).sum() > 100   # white legend text
    assert len(legend_lines(LEGEND, 1900)) == 1
    lines = legend_lines(LEGEND, 300)                                # a small frame: wrapped, nothing lost
    assert len(lines) > 1 and " | ".join(lines) == LEGEND
    assert all(text_size(ln, 0.45)[0] <= 300 for ln in lines if " | " in ln)


def test_cached_legend_equals_drawing_it():
    """The legend is drawn once per frame size and composited: the same pixels as drawing it on the frame."""
    from occpos.viz.overlay import _legend_onto, draw_legend

    frame = np.random.default_rng(3).integers(0, 256, (300, 500, 3), dtype=np.uint8)
    direct, cached = frame.copy(), frame.copy()
    _legend_onto(direct, LEGEND, 0.45)
    draw_legend(cached)
    assert (direct != frame).any()
    assert np.abs(direct.astype(int) - cached.astype(int)).max() <= 2
