"""Run a scene: people's 3D keypoints over time, projected through each camera by the detector model.

Vectorised over people x frames x keypoints: one ``Camera.project`` call and one occlusion test per camera.
Random streams are seeded per (seed, purpose, camera), so the output is identical for a seed and adding a
camera does not change the others' noise.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from occpos.atomic import write_text_atomic
from occpos.camera.model import Camera
from occpos.pose.keypoints import FrameKeypoints, Person
from occpos.simulate.anthropometry import ANATOMICAL_RATIOS, slow_bias
from occpos.simulate.body import NOMINAL_HEIGHT, Body, body_offsets_to_world, outward_to_left
from occpos.simulate.detector import DetectorModel
from occpos.simulate.occlusion import occluded
from occpos.simulate.paths import build_timeline, sample
from occpos.simulate.scene import Scene, load_scene, parse_scene

_ANKLES = (15, 16)
_HIPS = (11, 12)
_LEG_SAMPLES = 24           # points on the hip -> ankle line searched for the occluder edge (~4 cm apart)
_GHOST_HEIGHT = (1.6, 1.9)  # m, false-positive "people" heights (assumed)
_GHOST_NOISE = 3.0          # false positives are 3x noisier than real detections (assumed)
_BOX_MARGIN_X = 0.08        # bbox margins in units of the person's pixel height (assumed, COCO-like boxes)
_BOX_MARGIN_TOP = 0.06
_BOX_MARGIN_BOTTOM = 0.03


@dataclass
class SimResult:
    """Output of :func:`run_scene`.

    Attributes:
        scene: the parsed scene; seed: the seed used.
        cameras: name -> Camera; frames: name -> list of FrameKeypoints (dropped frames absent).
        truth: rows {frame, id, x, y, time, z, height} (m, s) for every frame a person is present.
        visits: rows {landmark, start_frame, end_frame, id} of standing periods on landmarks.
        world: (P, F, 17, 3) true anatomical keypoints (m); present: (P, F) bool; xy: (P, F, 2) m; heading
        (P, F) rad.
        reported: (P, F, 17, 3) m, the points the detector reports before pixel noise: ``world`` plus the
        detector convention's offset (scaled by height / 1.75 m) and the person's slow AR(1) bias.
        hidden: name -> (P, F, 17) bool keypoints hidden by occluders in that camera.
        times: (F,) s, frame times before per-camera offsets and jitter.
    """

    scene: Scene
    seed: int
    cameras: dict[str, Camera]
    frames: dict[str, list[FrameKeypoints]]
    truth: list[dict]
    visits: list[dict]
    landmarks: dict[str, np.ndarray]
    world: np.ndarray
    present: np.ndarray
    xy: np.ndarray
    heading: np.ndarray
    times: np.ndarray
    hidden: dict[str, np.ndarray] = field(default_factory=dict)
    reported: np.ndarray | None = None


def _as_scene(scene: Scene | str | Path | dict) -> Scene:
    if isinstance(scene, Scene):
        return scene
    if isinstance(scene, dict):
        return parse_scene(scene)
    return load_scene(scene)


def _floor_area(scene: Scene, xy: np.ndarray, present: np.ndarray) -> tuple[float, float, float, float]:
    if scene.floor_area is not None:
        return scene.floor_area
    pts = [xy[present]] if present.any() else []
    if scene.landmarks:
        pts.append(np.stack(list(scene.landmarks.values())))
    if not pts:
        return (-5.0, -5.0, 5.0, 5.0)
    allp = np.concatenate(pts)
    lo, hi = allp.min(axis=0) - 1.0, allp.max(axis=0) + 1.0  # 1 m margin (assumed)
    return (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))


def _bboxes(uv: np.ndarray, ok: np.ndarray, hpx: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """(M, 17, 2) px, (M, 17) bool, (M,) px -> (M, 4) boxes around the reported keypoints."""
    u = np.where(ok, uv[..., 0], np.nan)
    v = np.where(ok, uv[..., 1], np.nan)
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN rows: people with nothing reported
        box = np.stack([np.nanmin(u, 1) - _BOX_MARGIN_X * hpx, np.nanmin(v, 1) - _BOX_MARGIN_TOP * hpx,
                        np.nanmax(u, 1) + _BOX_MARGIN_X * hpx, np.nanmax(v, 1) + _BOX_MARGIN_BOTTOM * hpx], 1)
    w, h = size
    box[:, [0, 2]] = np.clip(box[:, [0, 2]], 0, w - 1)
    box[:, [1, 3]] = np.clip(box[:, [1, 3]], 0, h - 1)
    return np.nan_to_num(box)


def _detect(cam: Camera, det: DetectorModel, X: np.ndarray, xy: np.ndarray, heading: np.ndarray,
            height: np.ndarray, occluders: list, rng: np.random.Generator, t: np.ndarray,
            noise_gain: float = 1.0, reported: np.ndarray | None = None
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Detector on M person-instances: X (M, 17, 3) m anatomical keypoints (occlusion, invented ankles), xy (M, 2),
    heading (M,), height (M,), t (M,) s; ``reported`` (M, 17, 3) m the points it reports (default: X).

    Returns keypoints (M, 17, 3) (u, v, conf), detected (M,) bool, score (M,), bbox (M, 4), hidden (M, 17).
    """
    M = X.shape[0]
    C = cam.center
    head = np.c_[xy, height]
    foot = np.c_[xy, np.zeros(M)]
    R = X if reported is None else reported
    uv_all = cam.project(np.concatenate([R.reshape(-1, 3), head, foot]))
    uvk = uv_all[:M * 17].reshape(M, 17, 2)
    hpx = np.linalg.norm(uv_all[M * 17:M * 18] - uv_all[M * 18:], axis=1)
    hpx = np.nan_to_num(hpx)
    hidden = occluded(C, X, occluders, t[:, None]) if occluders else np.zeros((M, 17), bool)
    finite = np.isfinite(uvk).all(axis=2)
    sigma = noise_gain * det.pixel_sigma * det.scale[None, :] * hpx[:, None]        # (M, 17) px
    noisy = uvk + rng.standard_normal((M, 17, 2)) * sigma[..., None]
    conf = np.clip(det.conf_mean + det.conf_sigma * rng.standard_normal((M, 17)), det.conf_min, 1.0)
    view = xy - C[None, :2]
    away = (np.cos(heading) * view[:, 0] + np.sin(heading) * view[:, 1]) > 0
    conf[:, :5] = np.where(away[:, None], conf[:, :5] * det.back_conf_factor, conf[:, :5])
    missed = rng.random((M, 17)) < det.miss_keypoint
    ok = finite & ~hidden & ~missed
    # the "invented ankle": an occluded ankle reported at the occluder's edge on the leg, low confidence
    cand = hidden[:, list(_ANKLES)] & finite[:, list(_ANKLES)] & (rng.random((M, 2)) < det.invented_ankle)
    mi, side = np.nonzero(cand)
    if mi.size:
        hip, ank = X[mi, np.array(_HIPS)[side]], X[mi, np.array(_ANKLES)[side]]
        s = np.linspace(0.0, 1.0, _LEG_SAMPLES + 1)[1:]
        pts = hip[:, None, :] + s[None, :, None] * (ank - hip)[:, None, :]          # (n, S, 3)
        occ = occluded(C, pts, occluders, t[mi][:, None])
        first = np.argmax(occ, axis=1)                                               # first hidden sample
        good = occ.any(axis=1) & (first > 0)
        edge = pts[np.arange(len(mi)), np.maximum(first - 1, 0)]
        uv_e = cam.project(edge)
        kp = np.array(_ANKLES)[side]
        uv_e = uv_e + rng.standard_normal(uv_e.shape) * sigma[mi, kp][:, None]
        lo, hi = det.invented_range
        c_e = rng.uniform(lo, hi, size=len(mi))
        good &= np.isfinite(uv_e).all(axis=1)
        noisy[mi[good], kp[good]] = uv_e[good]
        conf[mi[good], kp[good]] = c_e[good]
        ok[mi[good], kp[good]] = True
    inimg = cam.in_image(np.nan_to_num(noisy.reshape(-1, 2), nan=-1e9)).reshape(M, 17)
    ok &= inimg
    detected = (ok.sum(axis=1) >= det.min_visible) & (rng.random(M) >= det.miss_person)
    kps = np.zeros((M, 17, 3))
    kps[..., :2] = np.where(ok[..., None], noisy, 0.0)
    kps[..., 2] = np.where(ok, conf, 0.0)
    with np.errstate(invalid="ignore"):
        score = np.where(ok.any(axis=1), kps[..., 2].sum(1) / np.maximum(ok.sum(1), 1), 0.0)
    bbox = _bboxes(noisy, ok, hpx, cam.image_size)
    return kps, detected, score, bbox, hidden


@dataclass
class _Motion:
    """Every person's true motion over the frames: world (P, F, 17, 3) m keypoints, present (P, F) bool,
    xy (P, F, 2) m, heading (P, F) rad, heights (P,) m; visits rows and (landmark, t0 s, t1 s) visit windows."""

    world: np.ndarray
    present: np.ndarray
    xy: np.ndarray
    heading: np.ndarray
    heights: np.ndarray
    visits: list[dict]
    visit_windows: list[tuple[str, float, float]]
    reported: np.ndarray | None = None


def _visit_rows(visits: list[tuple[str, float, float]], person_id: int, fps: float, F: int) -> list[dict]:
    """A person's timeline visits (landmark, t0 s, t1 s) -> rows {landmark, start_frame, end_frame, id} of the
    frames inside them (none when no frame is)."""
    rows = []
    for lm, t0, t1 in visits:
        f0 = int(np.ceil(t0 * fps - 1e-9))
        f1 = min(int(np.floor(t1 * fps + 1e-9)), F - 1)
        if f1 >= f0:
            rows.append({"landmark": lm, "start_frame": f0, "end_frame": f1, "id": person_id})
    return rows


def _person_body(sc: Scene, i: int, body_rng: np.random.Generator) -> Body:
    """Person ``i``'s body from the scene's population: stature (given, or drawn for the sex), ratios (given, or
    the anatomical table) with the person's spreads."""
    person, pop = sc.people[i], sc.population
    sex = person.sex if person.sex is not None else ("male" if body_rng.random() < 0.5 else "female")
    height = person.height if person.height is not None else pop.stature(sex, body_rng)
    spread = pop.ratio_spread if person.ratio_spread is None else person.ratio_spread
    return Body.draw(height, body_rng, person.proportion_sigma, person.width_scale, person.arm_swing,
                     person.ratios, ratio_spread=spread)


def _reported(sc: Scene, det: DetectorModel, i: int, body: Body, world: np.ndarray, heading: np.ndarray,
              seed: int) -> np.ndarray:
    """(F, 17, 3) m: what the detector reports for person ``i`` before pixel noise: the anatomical ``world``
    keypoints plus the convention's offset and a slow AR(1) bias, both in the body frame turned by ``heading``
    (F,) rad; the bias from its own stream (seed, 3, i)."""
    person, pop = sc.people[i], sc.population
    sigma = pop.bias_sigma if person.bias_sigma is None else person.bias_sigma
    bias = slow_bias(len(heading), 1.0 / sc.fps, sigma, pop.bias_tau, np.random.default_rng([seed, 3, i]))
    conv = outward_to_left(det.offsets) * body.height / NOMINAL_HEIGHT
    return world + body_offsets_to_world(bias + conv[None], heading)


def _people_motion(sc: Scene, times: np.ndarray, body_rng: np.random.Generator, det: DetectorModel,
                   seed: int) -> _Motion:
    """Draw every person's body (in scene order, from ``body_rng``) and sample their paths at ``times`` (F,) s."""
    F, P = len(times), len(sc.people)
    m = _Motion(np.zeros((P, F, 17, 3)), np.zeros((P, F), bool), np.zeros((P, F, 2)), np.zeros((P, F)),
                np.zeros(P), [], [], np.zeros((P, F, 17, 3)))
    for i, person in enumerate(sc.people):
        body = _person_body(sc, i, body_rng)
        m.heights[i] = body.height
        tl = build_timeline(person)
        smp = sample(tl, times)
        m.world[i] = body.keypoints(smp.xy, smp.heading, smp.phase, smp.walking, smp.stride)
        m.reported[i] = _reported(sc, det, i, body, m.world[i], smp.heading, seed)
        m.present[i], m.xy[i], m.heading[i] = smp.present, smp.xy, smp.heading
        m.visits += _visit_rows(tl.visits, person.id, sc.fps, F)
        m.visit_windows += [(lm, t0, t1) for lm, t0, t1 in tl.visits]
    m.visits.sort(key=lambda r: (r["start_frame"], r["id"]))
    return m


def _ghosts(cam: Camera, det: DetectorModel, ghost_body: Body, area: tuple[float, float, float, float], F: int,
            occluders: list, rng: np.random.Generator, times: np.ndarray) -> tuple:
    """False positives of one camera: ghost people on the floor ``area`` (x0, y0, x1, y1) m, Poisson per frame
    -> (frame of each (G,), and, when G > 0, keypoints, detected, score, bbox as :func:`_detect`; else Nones)."""
    n_fp = rng.poisson(det.false_positives, F) if det.false_positives > 0 else np.zeros(F, int)
    G = int(n_fp.sum())
    g_frame = np.repeat(np.arange(F), n_fp)
    if not G:
        return g_frame, None, None, None, None
    g_xy = np.c_[rng.uniform(area[0], area[2], G), rng.uniform(area[1], area[3], G)]
    g_h = rng.uniform(*_GHOST_HEIGHT, G)
    g_head = rng.uniform(0, 2 * np.pi, G)
    gX = ghost_body.keypoints(g_xy, g_head, np.zeros(G), np.zeros(G, bool), 1.0)
    gX[..., 2] *= g_h[:, None]
    g_det = DetectorModel(**{**det.__dict__, "miss_person": 0.0, "invented_ankle": 0.0,
                             "conf_mean": 0.35, "conf_sigma": 0.1, "conf_min": 0.15})
    gk, gd, gs, gb, _ = _detect(cam, g_det, gX, g_xy, g_head, g_h, occluders, rng, times[g_frame], _GHOST_NOISE)
    return g_frame, gk, gd, gs, gb


def _frame_list(cam: Camera, sc: Scene, fi: np.ndarray, pi: np.ndarray, real: tuple, ghosts: tuple,
                drop: np.ndarray, t_cam: np.ndarray, rng: np.random.Generator, model: str) -> list[FrameKeypoints]:
    """One camera's frames (dropped ones left out): the detected people of each frame (``real`` and ``ghosts``
    = (keypoints, detected, score, bbox) grouped by frame ``fi`` / the ghosts' frames), in random order; each
    frame records the detector's ``model`` name (keypoints JSONL ``model``: its keypoint convention)."""
    F = len(drop)
    kps, detected, score, bbox = real
    g_frame, gk, gd, gs, gb = ghosts
    G = len(g_frame)
    starts = np.searchsorted(fi, np.arange(F + 1))
    g_starts = np.searchsorted(g_frame, np.arange(F + 1)) if G else None
    out: list[FrameKeypoints] = []
    w, h = cam.image_size
    for f in range(F):
        if drop[f]:
            continue
        people: list[Person] = []
        for m in range(starts[f], starts[f + 1]):
            if detected[m]:
                people.append(Person(kps[m], float(score[m]), bbox[m], {"truth_id": sc.people[pi[m]].id}))
        if G:
            for g in range(g_starts[f], g_starts[f + 1]):
                if gd[g]:
                    people.append(Person(gk[g], float(gs[g]), gb[g], {"truth_id": -1}))
        if len(people) > 1:
            people = [people[j] for j in rng.permutation(len(people))]
        out.append(FrameKeypoints(frame=f, time=float(t_cam[f]), width=w, height=h, people=people,
                                  source=cam.name, extra={"model": model}))
    return out


def _simulate_camera(ci: int, cam: Camera, sc: Scene, seed: int, det: DetectorModel, m: _Motion,
                     pi: np.ndarray, fi: np.ndarray, times: np.ndarray, occluders: list,
                     area: tuple[float, float, float, float], ghost_body: Body
                     ) -> tuple[list[FrameKeypoints], np.ndarray]:
    """One camera's detections of the present person-frames (``pi``, ``fi``) and its ghosts, from its own random
    stream (seed, 2, ci) -> (frames, (P, F, 17) hidden keypoints)."""
    F = len(times)
    rng = np.random.default_rng([seed, 2, ci])
    if len(pi):
        kps, detected, score, bbox, hidden = _detect(cam, det, m.world[pi, fi], m.xy[pi, fi], m.heading[pi, fi],
                                                     m.heights[pi], occluders, rng, times[fi],
                                                     reported=m.reported[pi, fi])
    else:
        kps, detected, score, bbox = np.zeros((0, 17, 3)), np.zeros(0, bool), np.zeros(0), np.zeros((0, 4))
        hidden = np.zeros((0, 17), bool)
    hmask = np.zeros((len(sc.people), F, 17), bool)
    hmask[pi, fi] = hidden
    ghosts = _ghosts(cam, det, ghost_body, area, F, occluders, rng, times)
    drop = rng.random(F) < det.frame_drop
    jitter = det.time_jitter * rng.standard_normal(F) if det.time_jitter > 0 else np.zeros(F)
    t_cam = times + sc.time_offsets.get(cam.name, 0.0) + jitter
    return _frame_list(cam, sc, fi, pi, (kps, detected, score, bbox), ghosts, drop, t_cam, rng,
                       det.model_name), hmask


def run_scene(scene: Scene | str | Path | dict, seed: int | None = None) -> SimResult:
    """Simulate a scene (file path, mapping or parsed :class:`Scene`); ``seed`` None = the scene's seed."""
    sc = _as_scene(scene)
    seed = sc.seed if seed is None else int(seed)
    det = DetectorModel.from_dict(sc.detector)
    times = np.arange(sc.n_frames) / sc.fps
    body_rng = np.random.default_rng([seed, 1])
    m = _people_motion(sc, times, body_rng, det, seed)
    occluders = [replace(o, windows=[(t0, t1) for lm, t0, t1 in m.visit_windows if lm == o.during_visit])
                 if o.during_visit is not None else o for o in sc.occluders]
    pi, fi = np.nonzero(m.present)
    order = np.lexsort((pi, fi))       # frame-major, then person order
    pi, fi = pi[order], fi[order]
    truth = [{"frame": int(f), "id": sc.people[p].id, "x": float(m.xy[p, f, 0]), "y": float(m.xy[p, f, 1]),
              "time": float(times[f]), "z": 0.0, "height": float(m.heights[p])}
             for p, f in zip(pi, fi, strict=True)]
    area = _floor_area(sc, m.xy, m.present)
    frames: dict[str, list[FrameKeypoints]] = {}
    hidden_all: dict[str, np.ndarray] = {}
    ghost_body = Body(height=1.0, ratios=ANATOMICAL_RATIOS, lateral=Body.draw(1.75, body_rng, 0.0).lateral,
                      forward=Body.draw(1.75, body_rng, 0.0).forward)
    for ci, cam in enumerate(sc.cameras):
        frames[cam.name], hidden_all[cam.name] = _simulate_camera(ci, cam, sc, seed, det, m, pi, fi, times,
                                                                  occluders, area, ghost_body)
    return SimResult(scene=sc, seed=seed, cameras={c.name: c for c in sc.cameras}, frames=frames, truth=truth,
                     visits=m.visits, landmarks=dict(sc.landmarks), world=m.world, present=m.present, xy=m.xy,
                     heading=m.heading, times=times, hidden=hidden_all, reported=m.reported)


def _scene_copy(sc: Scene, seed: int) -> dict[str, Any]:
    """The scene mapping with cameras pointing at the written camera files and the seed used."""
    d = dict(sc.raw)
    d["cameras"] = [{"file": f"{c.name}.yaml", **({"time_offset": sc.time_offsets[c.name]}
                                                   if sc.time_offsets.get(c.name) else {})} for c in sc.cameras]
    d["seed"] = seed
    d.pop("duration", None)
    d["frames"] = sc.n_frames      # what was simulated (after any --frames cut)
    d.setdefault("name", sc.name)
    if sc.zones is not None:
        d["zones"] = "zones.yaml"  # written there by occpos.app.simulate_job (occpos.simulate.zones_section)
    return d


def write_result(result: SimResult, outdir: str | Path) -> list[Path]:
    """Write OUTDIR/<camera>.jsonl + <camera>.yaml, truth.csv, visits.csv / landmarks.csv (if any), scene.yaml."""
    import yaml

    from occpos.pose.keypoints import KeypointsWriter

    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    for name, cam in result.cameras.items():
        cam.save(outdir / f"{name}.yaml")
        written.append(outdir / f"{name}.yaml")
        with KeypointsWriter(outdir / f"{name}.jsonl") as wr:
            for fk in result.frames[name]:
                wr.write(fk)
        written.append(outdir / f"{name}.jsonl")
    lines = ["frame,id,x,y,time,z,height"]
    lines += [f"{r['frame']},{r['id']},{r['x']:.6f},{r['y']:.6f},{r['time']:.6f},{r['z']:.3f},{r['height']:.4f}"
              for r in result.truth]
    write_text_atomic(outdir / "truth.csv", "\n".join(lines) + "\n")
    written.append(outdir / "truth.csv")
    if result.visits:
        lines = ["landmark,start_frame,end_frame,id"]
        lines += [f"{v['landmark']},{v['start_frame']},{v['end_frame']},{v['id']}" for v in result.visits]
        write_text_atomic(outdir / "visits.csv", "\n".join(lines) + "\n")
        written.append(outdir / "visits.csv")
    if result.landmarks:
        lines = ["id,x,y"] + [f"{k},{v[0]:.4f},{v[1]:.4f}" for k, v in result.landmarks.items()]
        write_text_atomic(outdir / "landmarks.csv", "\n".join(lines) + "\n")
        written.append(outdir / "landmarks.csv")
    write_text_atomic(outdir / "scene.yaml", yaml.safe_dump(_scene_copy(result.scene, result.seed), sort_keys=False))
    written.append(outdir / "scene.yaml")
    return written
