"""Landmark mode (thesis Tables 5.5-5.8) on hand-computed cases, and automatic still periods."""

from __future__ import annotations

import math

import numpy as np
import pytest

from occpos.evaluate.landmarks import assign_still_periods, evaluate_visits, still_periods, summary_line, table_text

LMS = {"L1": np.array([1.0, 1.0]), "L2": np.array([5.0, 5.0])}


def rows(track, frames, xy, dt=0.1):
    return [{"frame": f, "time": f * dt, "track_id": track, "x": p[0], "y": p[1]}
            for f, p in zip(frames, xy, strict=True)]


def test_visit_table_hand_case():
    est = rows(1, range(4), [(1.1, 1.0), (1.3, 1.0), (1.1, 1.2), (1.1, 1.2)])
    est += rows(2, range(4), [(3.0, 3.0)] * 4)            # another track, farther from L1: not chosen
    visits = [{"landmark": "L1", "start": 0, "end": 3, "unit": "frame"},
              {"landmark": "L2", "start": 10.0, "end": 12.0, "unit": "time"}]   # no rows -> missing
    r = evaluate_visits(est, LMS, visits)
    a, b = r["rows"]
    assert a["track_id"] == "1" and a["n"] == 4
    # mean (1.15, 1.10); |error| = sqrt(0.15^2 + 0.10^2) = 0.180278
    assert (a["x"], a["y"]) == pytest.approx((1.15, 1.10))
    assert a["error"] == pytest.approx(math.hypot(0.15, 0.10))
    # var_x = (3 * 0.05^2 + 0.15^2) / 4 = 0.0075; var_y = 4 * 0.1^2 / 4 = 0.01; std = sqrt(0.0175)
    assert a["std"] == pytest.approx(math.sqrt(0.0175))
    # largest deviation from the mean: (1.3, 1.0) - (1.15, 1.1) = (0.15, -0.1) -> 0.180278
    assert a["max_dev"] == pytest.approx(math.hypot(0.15, 0.1))
    assert b["n"] == 0 and math.isnan(b["error"])
    s = r["summary"]
    assert s["visits"] == 2 and s["visits_without_estimate"] == 1
    assert s["mean_error"] == pytest.approx(math.hypot(0.15, 0.10)) == s["max_error"]
    text = table_text(r)
    assert "L1" in text and "0.180" in text and "no estimate" in text
    assert summary_line(r).startswith("summary: visits=2 missing=1 mean_error=0.180m")


def test_visit_by_time_window():
    est = rows(1, range(30), [(5.0 + 0.01 * (i % 3), 5.0) for i in range(30)])
    r = evaluate_visits(est, LMS, [{"landmark": "L2", "start": 1.0, "end": 1.95, "unit": "time"}])
    # times 1.0 .. 1.9 (frames 10..19): 10 rows
    assert r["rows"][0]["n"] == 10


def test_still_periods_and_assignment():
    stand1 = rows(1, range(0, 30), [(1.0 + 0.02 * (i % 2), 1.0) for i in range(30)])     # 3 s at L1
    walk = rows(1, range(30, 60), [(1.0 + 0.133 * k, 1.0 + 0.133 * k) for k in range(1, 31)])  # ~1.9 m/s
    stand2 = rows(1, range(60, 90), [(5.05, 5.0)] * 30)                                   # 3 s near L2
    far = rows(2, range(0, 40), [(9.0, 9.0)] * 40)                                        # still, far away
    est = stand1 + walk + stand2 + far
    periods = still_periods(est, radius=0.25, min_duration=2.0)
    # the first walk sample (1.133, 1.133) is 0.18 m from the running mean (1.01, 1.0) <= 0.25 m, so it joins
    # the first still period (frames 0-30); the next one (1.266, 1.266) is 0.36 m away and ends it
    assert [(p["track_id"], p["start_frame"], p["end_frame"]) for p in periods] == [
        ("1", 0, 30), ("2", 0, 39), ("1", 59, 89)]   # the last walk sample (4.99, 4.99) is 0.06 m from L2's
    visits, report = assign_still_periods(periods, LMS, max_distance=1.0)
    assert sorted(v["landmark"] for v in visits) == ["L1", "L2"]
    unassigned = [a for a in report if a["landmark"] is None]
    assert len(unassigned) == 1 and unassigned[0]["nearest"] == "L2"
    r = evaluate_visits(est, LMS, visits)
    errs = {row["landmark"]: row["error"] for row in r["rows"]}
    # L1: x = (30 + 15 * 0.02 + 1.133) / 31 = 1.013968, y = (30 + 1.133) / 31 = 1.004290
    assert errs["L1"] == pytest.approx(math.hypot(31.433 / 31 - 1, 31.133 / 31 - 1))
    # L2: x = (4.99 + 30 * 5.05) / 31, y = (4.99 + 30 * 5.0) / 31
    assert errs["L2"] == pytest.approx(math.hypot((4.99 + 151.5) / 31 - 5, (4.99 + 150) / 31 - 5))


def test_text_and_markdown_tables_agree():
    from occpos.evaluate.landmarks import table_markdown

    res = {"rows": [{"landmark": "21", "x": 1.0, "y": 2.0, "error": 0.0123, "std": 0.002, "max_dev": 0.01, "n": 5,
                     "track_id": 3}, {"landmark": "22", "n": 0}]}
    text, md = table_text(res).splitlines(), table_markdown(res).splitlines()
    assert text[1].split() == ["21", "1.000", "2.000", "0.012", "0.002", "0.010", "5"]
    assert [c.strip() for c in md[2].strip("|").split("|")] == text[1].split() + ["3"]
    assert "no estimate" in text[2] and md[3].endswith("| 0 | none |")
