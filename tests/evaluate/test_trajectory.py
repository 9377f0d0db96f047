"""Trajectory metrics on hand-worked cases (the arithmetic is in the comments)."""

from __future__ import annotations

import pytest

from occpos.evaluate.trajectory import evaluate_trajectory, summary_line


def P(frame, tid, x, y, predicted=False):
    return {"frame": frame, "time": frame * 0.1, "track_id": tid, "x": x, "y": y, "predicted": predicted}


def T(frame, gid, x, y):
    return {"frame": frame, "id": gid, "x": x, "y": y}


def case1():
    # truth A at (0, 0) and B at (5, 0) in frames 0..2
    truth = [T(f, g, x, 0.0) for f in range(3) for g, x in (("A", 0.0), ("B", 5.0))]
    est = [P(0, 1, 0.1, 0.0), P(1, 1, 0.2, 0.0), P(2, 1, 0.0, 0.3),   # A: d = 0.1, 0.2, 0.3
           P(0, 2, 5.0, 0.4),                                           # B f0: d = 0.4
           P(2, 3, 5.0, 0.0),                                           # B f2: d = 0, new track id
           P(1, 4, 10.0, 10.0)]                                         # false positive
    return est, truth


def test_clear_mod_hand_case():
    r = evaluate_trajectory(*case1(), gate=0.5)
    # N_gt = 6; TP = 5 (A x3, B f0, B f2); FN = 1 (B f1); FP = 1 (track 4)
    assert (r["N_gt"], r["TP"], r["FN"], r["FP"]) == (6, 5, 1, 1)
    assert r["MODA"] == pytest.approx(1 - 2 / 6)
    # MODP = [(1-.1/.5) + (1-.2/.5) + (1-.3/.5) + (1-.4/.5) + (1-0)] / 5 = (.8+.6+.4+.2+1) / 5 = 0.6
    assert r["MODP"] == pytest.approx(0.6)
    assert r["precision"] == pytest.approx(5 / 6) and r["recall"] == pytest.approx(5 / 6)
    # errors [0, .1, .2, .3, .4]: mean .2, median .2, p90 = .3 + 0.6 * .1 = .36 (linear), max .4
    assert r["mean_error"] == pytest.approx(0.2)
    assert r["median_error"] == pytest.approx(0.2)
    assert r["p90_error"] == pytest.approx(0.36)
    assert r["max_error"] == pytest.approx(0.4)


def test_identity_metrics_hand_case():
    r = evaluate_trajectory(*case1(), gate=0.5)
    # B matched track 2 at f0 and track 3 at f2 -> 1 switch; MOTA = 1 - (FN + FP + IDSW) / N_gt = 1 - 3/6
    assert r["IDSW"] == 1
    assert r["MOTA"] == pytest.approx(0.5)
    # m(A,1) = 3, m(B,2) = 1, m(B,3) = 1; best assignment A->1, B->2 (or 3): IDTP = 4; N_est = 6
    # IDF1 = 2 * 4 / (6 + 6) = 2/3; IDP = IDR = 4/6
    assert r["IDTP"] == 4
    assert r["IDF1"] == pytest.approx(2 / 3)
    assert r["IDP"] == pytest.approx(4 / 6) and r["IDR"] == pytest.approx(4 / 6)


def test_hungarian_beats_greedy_and_gate_is_inclusive():
    # g1 (0,0), g2 (0.9,0); h1 (0.5,0): d(g1) = 0.5 (= gate, allowed), d(g2) = 0.4; h2 (1.35,0): d(g2) = 0.45.
    # Greedy (smallest first) would take g2-h1 and leave g1 unmatched; Hungarian matches g1-h1 and g2-h2.
    truth = [T(0, "g1", 0.0, 0.0), T(0, "g2", 0.9, 0.0)]
    est = [P(0, 1, 0.5, 0.0), P(0, 2, 1.35, 0.0)]
    r = evaluate_trajectory(est, truth, gate=0.5)
    assert r["TP"] == 2 and r["FP"] == 0 and r["FN"] == 0
    # MODP = [(1 - .5/.5) + (1 - .45/.5)] / 2 = (0 + 0.1) / 2 = 0.05
    assert r["MODP"] == pytest.approx(0.05)
    # gate 0.49: g1 has no partner; g2 takes the cheaper of h1 (0.4) and h2 (0.45) -> TP 1, FN 1, FP 1
    r2 = evaluate_trajectory(est, truth, gate=0.49)
    assert (r2["TP"], r2["FN"], r2["FP"]) == (1, 1, 1)
    assert r2["mean_error"] == pytest.approx(0.4)


def test_id_switch_and_idf1_sequential_truths():
    # A frames 0-3 at (0,0), B frames 4-7 at (3,0); track 1 follows A then B (frames 4,5), track 2 B (6,7)
    truth = [T(f, "A", 0.0, 0.0) for f in range(4)] + [T(f, "B", 3.0, 0.0) for f in range(4, 8)]
    est = [P(f, 1, 0.0, 0.0) for f in range(4)] + [P(f, 1, 3.0, 0.0) for f in (4, 5)] + \
          [P(f, 2, 3.0, 0.0) for f in (6, 7)]
    r = evaluate_trajectory(est, truth)
    # B: track 1 (frames 4, 5) then track 2 (6, 7) -> one switch; MOTA = 1 - 1/8 = 0.875
    assert r["IDSW"] == 1 and r["MOTA"] == pytest.approx(0.875)
    # m(A,1) = 4, m(B,1) = 2, m(B,2) = 2: A->1, B->2, IDTP = 6, IDF1 = 12 / 16 = 0.75
    assert r["IDTP"] == 6 and r["IDF1"] == pytest.approx(0.75)
    assert r["MODA"] == pytest.approx(1.0)


def test_mot_keeps_correspondence_within_gate():
    # frame 0: A-1 (d .1); frame 1: track 1 at d .3 and track 2 at d .05 -> CLEAR MOT keeps 1 (no switch),
    # the per-frame MOD Hungarian takes the closer track 2; track 1 or 2 is then a FP either way.
    truth = [T(0, "A", 0.0, 0.0), T(1, "A", 0.0, 0.0)]
    est = [P(0, 1, 0.1, 0.0), P(1, 1, 0.3, 0.0), P(1, 2, 0.05, 0.0)]
    r = evaluate_trajectory(est, truth)
    assert r["IDSW"] == 0
    assert r["mean_error"] == pytest.approx((0.1 + 0.05) / 2)
    assert r["FP"] == 1 and r["MOT_FP"] == 1


def test_frame_range_and_predicted_rows():
    est, truth = case1()
    est.append(P(2, 5, 20.0, 20.0, predicted=True))
    r = evaluate_trajectory(est, truth, frames=(0, 1))
    # frames 0-1: N_gt = 4; TP = 3 (A f0, A f1, B f0); FN = 1; FP = 1 (track 4 in f1)
    assert (r["N_gt"], r["TP"], r["FN"], r["FP"]) == (4, 3, 1, 1)
    r_all = evaluate_trajectory(est, truth)
    r_no = evaluate_trajectory(est, truth, include_predicted=False)
    assert r_all["FP"] == 2 and r_no["FP"] == 1 and r_all["predicted_rows"] == 1


def test_summary_line_format():
    line = summary_line(evaluate_trajectory(*case1()))
    assert line.startswith("summary: MODA=0.667 MODP=0.600 precision=0.833 recall=0.833 mean_error=0.200m")
    assert "IDF1=0.667 IDSW=1" in line


def test_agrees_with_motmetrics_when_installed():
    """Cross-check against py-motmetrics (not a dependency: it needs pandas; skipped when absent)."""
    mm = pytest.importorskip("motmetrics")
    import numpy as np

    from occpos.simulate import run_scene

    res = run_scene({"fps": 10.0, "frames": 60, "cameras": [{"file": str(
        __import__("pathlib").Path(__file__).resolve().parents[2] / "calib" / "thesis_irl_cam.yaml")}],
        "people": [{"id": 1, "start": [4.0, 2.0], "path": [{"to": [7.0, 9.0]}]},
                   {"id": 2, "start": [7.0, 2.0], "path": [{"to": [4.0, 9.0]}]}]})
    rng = np.random.default_rng(0)
    truth = res.truth
    # estimates: truth + noise, ids swapped half way, some dropped, some false positives
    est = [P(r["frame"], (r["id"] if r["frame"] < 30 else 3 - r["id"]), r["x"] + rng.normal(0, 0.15),
             r["y"] + rng.normal(0, 0.15)) for r in truth if rng.random() > 0.1]
    est += [P(f, 9, 5.0 + rng.normal(0, 0.3), 5.0) for f in range(0, 60, 7)]
    ours = evaluate_trajectory(est, truth, gate=0.5)
    acc = mm.MOTAccumulator(auto_id=False)
    for f in range(60):
        G = [(r["id"], r["x"], r["y"]) for r in truth if r["frame"] == f]
        H = [(int(e["track_id"]), e["x"], e["y"]) for e in est if e["frame"] == f]
        D = mm.distances.norm2squared_matrix(np.array([g[1:] for g in G]).reshape(-1, 2),
                                             np.array([h[1:] for h in H]).reshape(-1, 2), max_d2=0.25)
        acc.update([g[0] for g in G], [h[0] for h in H], np.sqrt(D), frameid=f)
    s = mm.metrics.create().compute(acc, metrics=["mota", "idf1", "num_switches", "motp"], name="x").iloc[0]
    assert ours["MOTA"] == pytest.approx(s["mota"]) and ours["IDF1"] == pytest.approx(s["idf1"])
    assert ours["IDSW"] == s["num_switches"] and ours["MOTP"] == pytest.approx(s["motp"])


def test_no_estimates_at_all():
    truth = [T(f, "A", 0.0, 0.0) for f in range(5)]
    r = evaluate_trajectory([], truth)
    # every truth a miss: MODA = 1 - 5/5 = 0, recall 0, precision undefined, no errors
    assert (r["TP"], r["FN"], r["FP"], r["MODA"], r["recall"]) == (0, 5, 0, 0.0, 0.0)
    assert r["precision"] != r["precision"] and r["mean_error"] != r["mean_error"]
    assert "precision=nan" in summary_line(r)
