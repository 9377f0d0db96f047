"""Trajectory metrics on the floor plane: CLEAR-MOD detection metrics, CLEAR-MOT / identity metrics, errors.

Conventions (all distances Euclidean on the floor, metres; ``gate`` = the distance threshold ``t_d``):

- **Per-frame matching (MOD)**: in every frame, truth and estimates are matched by the Hungarian algorithm
  on the distance matrix, pairs farther than ``gate`` forbidden (the WILDTRACK / MVDet ``CLEAR_MOD_HUN``
  evaluation, Chavdarova et al. 2018; Hou et al. 2020 use ``t_d`` = 0.5 m). A pair with ``d <= gate`` is a true
  positive; unmatched truths are misses (FN), unmatched estimates false positives (FP).
- ``MODA = 1 - (FN + FP) / N_gt``; ``MODP = sum_matches (1 - d / gate) / TP`` (MVDet ``evaluateDetection_py``
  computes exactly this, reported there x100; here as a fraction); ``precision = TP / (TP + FP)``,
  ``recall = TP / N_gt``. Matched-error statistics (mean, median, p90 with linear interpolation, max) are over
  the MOD matches.
- **CLEAR MOT** (Bernardin & Stiefelhagen 2008, as implemented by py-motmetrics): a truth keeps its previous
  estimate when that estimate is present and within the gate; the rest are matched by Hungarian. An identity
  switch (IDSW) is counted when a truth is matched to a different track than at its last match.
  ``MOTA = 1 - (FN + FP + IDSW) / N_gt``, ``MOTP`` = mean matched distance (m).
- **Identity metrics** (Ristani et al. 2016): ``m(g, h)`` = frames in which truth g and track h are both present
  and within the gate; one global bipartite assignment of truths to tracks maximises ``IDTP = sum m``;
  ``IDFN = N_gt - IDTP``, ``IDFP = N_est - IDTP``, ``IDF1 = 2 IDTP / (N_gt + N_est)``, ``IDP = IDTP / N_est``,
  ``IDR = IDTP / N_gt``.

Cross-check (measured here): MOTA, MOTP, IDSW, IDF1, IDP, IDR equal py-motmetrics 1.4.0 (numpy 2.4.6, pandas
3.1.2, throw-away venv) exactly on the hand cases of the tests and on tracker output of the crossing, walk,
static and WILDTRACK scenes; motmetrics is not a dependency because it needs pandas (and numeric ids).

Evaluated frames: ``frames=(a, b)`` inclusive, else from the first to the last truth frame; estimates outside
are ignored; a frame without truth rows contributes only false positives.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.optimize import linear_sum_assignment

from occpos.evaluate.io import positions_from_rows, truth_from_rows

_FORBID = 1e9  # cost of a pair beyond the gate (finite for linear_sum_assignment)


def _groups(frames: np.ndarray) -> dict[int, np.ndarray]:
    if len(frames) == 0:
        return {}
    order = np.argsort(frames, kind="stable")
    f = frames[order]
    uniq, start = np.unique(f, return_index=True)
    ends = np.r_[start[1:], len(f)]
    return {int(u): order[s:e] for u, s, e in zip(uniq, start, ends, strict=True)}


def _hungarian(D: np.ndarray, gate: float) -> tuple[np.ndarray, np.ndarray]:
    """(G, H) distances -> matched (rows, cols) with d <= gate, maximising the match count, then minimum sum."""
    if D.size == 0:
        return np.zeros(0, int), np.zeros(0, int)
    cost = np.where(D <= gate, D, _FORBID)
    r, c = linear_sum_assignment(cost)
    ok = D[r, c] <= gate
    return r[ok], c[ok]


def _stats(d: np.ndarray) -> dict[str, float]:
    if d.size == 0:
        return {"mean_error": float("nan"), "median_error": float("nan"), "p90_error": float("nan"),
                "max_error": float("nan"), "rmse": float("nan")}
    return {"mean_error": float(d.mean()), "median_error": float(np.median(d)),
            "p90_error": float(np.percentile(d, 90)), "max_error": float(d.max()),
            "rmse": float(np.sqrt(np.mean(d ** 2)))}


def _ratio(a: float, b: float) -> float:
    return float(a) / float(b) if b else float("nan")


def evaluate_trajectory(positions_rows: Any, truth_rows: Any, gate: float = 0.5,
                        frames: tuple[int, int] | None = None, include_predicted: bool = True) -> dict:
    """Metrics of estimated tracks against truth (see the module docstring for the conventions).

    positions_rows: list of dicts or column dict with frame, time, track_id, x, y[, predicted];
    truth_rows: list of dicts or column dict with frame, id, x, y[, time]. Returns a dict of metrics
    (fractions 0-1, metres) plus ``matches`` (per-match arrays for plots) and ``per_track`` / ``per_truth``.
    """
    if not gate > 0:
        raise ValueError("gate must be positive (m)")
    est = positions_from_rows(positions_rows)
    gt = truth_from_rows(truth_rows)
    n_pred_rows = int(est["predicted"].sum())
    if not include_predicted:
        keep = ~est["predicted"]
        est = {k: v[keep] for k, v in est.items()}
    if frames is None:
        if len(gt["frame"]) == 0:
            raise ValueError("truth is empty and no frame range was given")
        frames = (int(gt["frame"].min()), int(gt["frame"].max()))
    a, b = frames
    ein = (est["frame"] >= a) & (est["frame"] <= b)
    gin = (gt["frame"] >= a) & (gt["frame"] <= b)
    est = {k: v[ein] for k, v in est.items()}
    gt = {k: v[gin] for k, v in gt.items()}
    eg, gg = _groups(est["frame"]), _groups(gt["frame"])
    gt_ids = sorted(set(gt["id"].tolist()), key=_natural)
    tr_ids = sorted(set(est["track_id"].tolist()), key=_natural)
    gi = {g: i for i, g in enumerate(gt_ids)}
    ti = {t: i for i, t in enumerate(tr_ids)}
    overlap = np.zeros((len(gt_ids), len(tr_ids)), np.int64)      # IDF1 m(g, h)
    tp = fp = fn = 0
    mot_tp = mot_fp = mot_fn = idsw = 0
    mot_d: list[float] = []
    last: dict[str, str] = {}                                     # truth -> last matched track (MOT)
    m_frame, m_gt, m_tr, m_d, m_ex, m_ey, m_time = [], [], [], [], [], [], []
    for f in sorted(set(eg) | set(gg)):
        gidx = gg.get(f, np.zeros(0, int))
        hidx = eg.get(f, np.zeros(0, int))
        G = np.c_[gt["x"][gidx], gt["y"][gidx]]
        H = np.c_[est["x"][hidx], est["y"][hidx]]
        D = np.linalg.norm(G[:, None, :] - H[None, :, :], axis=2) if len(gidx) and len(hidx) else \
            np.zeros((len(gidx), len(hidx)))
        # --- MOD: per-frame Hungarian
        r, c = _hungarian(D, gate)
        tp += len(r)
        fn += len(gidx) - len(r)
        fp += len(hidx) - len(r)
        gids, tids = gt["id"][gidx], est["track_id"][hidx]
        m_frame += [f] * len(r)
        m_gt += gids[r].tolist()
        m_tr += tids[c].tolist()
        m_d += D[r, c].tolist()
        m_ex += (H[c, 0] - G[r, 0]).tolist()
        m_ey += (H[c, 1] - G[r, 1]).tolist()
        m_time += est["time"][hidx][c].tolist()
        # --- IDF1 overlaps
        rr, cc = np.nonzero(D <= gate)
        if rr.size:
            np.add.at(overlap, (np.array([gi[g] for g in gids[rr]]), np.array([ti[t] for t in tids[cc]])), 1)
        # --- CLEAR MOT: keep previous correspondences within the gate, Hungarian for the rest
        keep_r, keep_c = [], []
        tcol = {t: j for j, t in enumerate(tids)}
        for i, g in enumerate(gids):
            j = tcol.get(last.get(g, None), None) if g in last else None
            if j is not None and D[i, j] <= gate and j not in keep_c:
                keep_r.append(i)
                keep_c.append(j)
        rest_r = np.array([i for i in range(len(gidx)) if i not in keep_r], int)
        rest_c = np.array([j for j in range(len(hidx)) if j not in keep_c], int)
        r2, c2 = _hungarian(D[np.ix_(rest_r, rest_c)], gate) if rest_r.size and rest_c.size else ([], [])
        pairs = list(zip(keep_r, keep_c, strict=True)) + [(rest_r[i], rest_c[j]) for i, j in zip(r2, c2,
                                                                                                    strict=True)]
        for i, j in pairs:
            g, t = gids[i], tids[j]
            if g in last and last[g] != t:
                idsw += 1
            last[g] = t
            mot_d.append(float(D[i, j]))
        mot_tp += len(pairs)
        mot_fn += len(gidx) - len(pairs)
        mot_fp += len(hidx) - len(pairs)
    n_gt, n_est = len(gt["frame"]), len(est["frame"])
    d = np.array(m_d)
    # --- IDF1: global assignment maximising IDTP
    if overlap.size:
        r, c = linear_sum_assignment(-overlap)
        idtp = int(overlap[r, c].sum())
        id_map = {gt_ids[i]: tr_ids[j] for i, j in zip(r, c, strict=True) if overlap[i, j] > 0}
    else:
        idtp, id_map = 0, {}
    res: dict[str, Any] = {
        "gate": float(gate), "frames": [int(a), int(b)], "n_frames": int(b - a + 1),
        "N_gt": n_gt, "N_est": n_est, "predicted_rows": n_pred_rows, "include_predicted": include_predicted,
        "TP": tp, "FP": fp, "FN": fn,
        "MODA": 1.0 - _ratio(fn + fp, n_gt) if n_gt else float("nan"),
        "MODP": float(np.sum(1.0 - d / gate) / tp) if tp else float("nan"),
        "precision": _ratio(tp, tp + fp), "recall": _ratio(tp, n_gt),
        **_stats(d),
        "mean_error_x": float(np.mean(m_ex)) if m_ex else float("nan"),
        "mean_error_y": float(np.mean(m_ey)) if m_ey else float("nan"),
        "MOTA": 1.0 - _ratio(mot_fn + mot_fp + idsw, n_gt) if n_gt else float("nan"),
        "MOTP": float(np.mean(mot_d)) if mot_d else float("nan"),
        "IDSW": idsw, "MOT_TP": mot_tp, "MOT_FP": mot_fp, "MOT_FN": mot_fn,
        "IDTP": idtp, "IDFP": n_est - idtp, "IDFN": n_gt - idtp,
        "IDF1": _ratio(2 * idtp, n_gt + n_est), "IDP": _ratio(idtp, n_est), "IDR": _ratio(idtp, n_gt),
        "n_truth_ids": len(gt_ids), "n_tracks": len(tr_ids), "id_map": id_map,
    }
    res["matches"] = {"frame": np.array(m_frame, np.int64), "gt": np.array(m_gt, object),
                      "track": np.array(m_tr, object), "d": d, "ex": np.array(m_ex), "ey": np.array(m_ey),
                      "time": np.array(m_time)}
    per_truth = {}
    for g in gt_ids:
        sel = res["matches"]["gt"] == g
        n = int(np.sum(gt["id"] == g))
        per_truth[g] = {"frames": n, "matched": int(sel.sum()), "recall": _ratio(int(sel.sum()), n),
                        "track": id_map.get(g), **_stats(d[sel])}
    per_track = {}
    for t in tr_ids:
        sel = res["matches"]["track"] == t
        per_track[t] = {"rows": int(np.sum(est["track_id"] == t)), "matched": int(sel.sum()), **_stats(d[sel])}
    res["per_truth"], res["per_track"] = per_truth, per_track
    res["_est"], res["_gt"] = est, gt
    return res


def _natural(s: str) -> tuple:
    try:
        return (0, float(s), s)
    except ValueError:
        return (1, 0.0, s)


def summary_line(res: dict) -> str:
    """The one-line summary printed last by ``occpos evaluate --truth``."""
    def f(v: float) -> str:
        return "nan" if v != v else f"{v:.3f}"

    def m(v: float) -> str:  # metres: the unit only on numbers
        return "nan" if v != v else f"{v:.3f}m"

    return (f"summary: MODA={f(res['MODA'])} MODP={f(res['MODP'])} precision={f(res['precision'])} "
            f"recall={f(res['recall'])} mean_error={m(res['mean_error'])} median_error={m(res['median_error'])} "
            f"p90_error={m(res['p90_error'])} max_error={m(res['max_error'])} MOTA={f(res['MOTA'])} "
            f"IDF1={f(res['IDF1'])} IDSW={res['IDSW']} gate={res['gate']:g}m")
