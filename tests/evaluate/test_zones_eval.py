"""``occpos evaluate --truth T --zones Z``: hand-worked zone metrics (recall, onset delay, false protective time
and trips per hour, fault time) on a 10 Hz walk past the square [0, 2]^2.

Zone: S = 2 m/s * (0.25 + 0.5) s = 1.5 m, warning to 2.5 m, restart_delay 0.5 s, max_age 0.5 s. A person at
x = 3 (d = 1 m) is protective, at x = 10 (d = 8 m) clear.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from occpos.cli import main
from occpos.evaluate.zones import evaluate_zones
from occpos.zones.spec import read_zones

FAR, NEAR = 10.0, 3.0


def zone_file(tmp_path):
    path = tmp_path / "zones.yaml"
    path.write_text("format: occpos-zones/1\napproach_speed: 2.0\nstop_time: 0.5\nresponse_time: 0.25\n"
                    "intrusion: 0.0\nconfidence: 0.95\nrestart_delay: 0.5\nmax_age: 0.5\nzones:\n"
                    "  - name: press\n    polygon: [[0, 0], [2, 0], [2, 2], [0, 2]]\n    warning_margin: 1.0\n")
    return path


def write(tmp_path, truth_x, tracked_x):
    """Per frame k (t = 0.1 k) the truth and the tracked x of one person at y = 1 (None: nobody that frame)."""
    (tmp_path / "truth.csv").write_text("frame,id,x,y,time\n" + "".join(
        f"{k},1,{x},1.0,{0.1 * k:.1f}\n" for k, x in enumerate(truth_x) if x is not None))
    (tmp_path / "positions.csv").write_text("frame,time,track_id,x,y,cov_xx,cov_xy,cov_yy,predicted\n" + "".join(
        f"{k},{0.1 * k:.1f},7,{x},1.0,0,0,0,false\n" for k, x in enumerate(tracked_x) if x is not None))
    return tmp_path / "positions.csv", tmp_path / "truth.csv"


def walk(near: range, n: int = 50):
    return [NEAR if k in near else FAR for k in range(n)]


def test_a_late_onset_a_lagging_exit_and_a_false_trip_by_hand(tmp_path):
    # truth near in frames 10-19: protective from 1.0 s (onset) to frame 24 (restart_delay 0.5 s after 2.0 s).
    # tracked: near in frames 12-21 (2 frames late) and, falsely, 40-41; nobody tracked in frames 30-35.
    tracked = walk(range(12, 22))
    tracked[40] = tracked[41] = NEAR
    for k in range(30, 36):
        tracked[k] = None
    pos, truth = write(tmp_path, walk(range(10, 20)), tracked)
    res = evaluate_zones(pos, truth, read_zones(zone_file(tmp_path)))
    m = res["zones"]["press"]
    assert res["frame_period_s"] == pytest.approx(0.1) and res["duration_s"] == pytest.approx(5.0)
    assert res["delay_target_s"] == pytest.approx(0.35)
    assert (m["truth_onsets"], m["matched_onsets"], m["recall"]) == (1, 1, 1.0)
    assert m["delay_mean"] == pytest.approx(0.2) and m["delay_max"] == pytest.approx(0.2)
    # tracked exit at frame 26 (22 + 0.4 s) is inside the truth's 0.5 s tail (2.4, 2.9] s: not false.
    # the false trip: protective frames 40-46 (41 + restart_delay) = 0.7 s over 5 s -> 504 s/h, 1 trip -> 720 /h
    assert m["false_protective_s"] == pytest.approx(0.7)
    assert m["false_protective_s_per_hour"] == pytest.approx(504.0)
    assert (m["false_trips"], m["false_trips_per_hour"]) == (1, pytest.approx(720.0))
    assert m["fault_s"] == 0.0                        # frames without rows are empty frames, not lost cameras
    # the start-up interlock (frames 0-4 of both runs) is neither an onset nor false protective
    assert m["truth_protective_s"] == pytest.approx(0.5 + 1.5) and m["protective_s"] == pytest.approx(0.5 + 1.5 + 0.7)


def test_a_missed_onset_has_no_delay_and_recall_zero(tmp_path):
    pos, truth = write(tmp_path, walk(range(10, 20)), walk(range(0)))
    m = evaluate_zones(pos, truth, read_zones(zone_file(tmp_path)))["zones"]["press"]
    assert (m["truth_onsets"], m["matched_onsets"], m["recall"], m["delay_mean"]) == (1, 0, 0.0, None)
    assert m["onsets"] == [{"onset_time": 1.0, "end_time": pytest.approx(2.4), "matched": False, "delay": None}]


def test_an_early_tracked_onset_gives_delay_zero_and_no_onset_gives_recall_none(tmp_path):
    pos, truth = write(tmp_path, walk(range(20, 30)), walk(range(17, 30)))
    m = evaluate_zones(pos, truth, read_zones(zone_file(tmp_path)))["zones"]["press"]
    assert m["delay_max"] == 0.0 and m["false_protective_s"] == pytest.approx(0.3)   # frames 17-19: truth clear
    assert m["false_trips"] == 0                      # that episode overlaps the truth's: early, not a false trip
    pos, truth = write(tmp_path, walk(range(10, 20)), walk(range(6, 20)))
    m = evaluate_zones(pos, truth, read_zones(zone_file(tmp_path)))["zones"]["press"]
    assert m["false_protective_s"] == 0.0             # frames 6-9 are in the start-up's restart_delay tail
    pos, truth = write(tmp_path, walk(range(0)), walk(range(0)))
    m = evaluate_zones(pos, truth, read_zones(zone_file(tmp_path)))["zones"]["press"]
    assert m["recall"] is None and m["truth_onsets"] == 0 and m["false_trips"] == 0


def test_the_cli_writes_zones_json_and_the_two_runs(tmp_path, capsys):
    pos, truth = write(tmp_path, walk(range(10, 20)), walk(range(12, 22)))
    out = tmp_path / "eval"
    assert main(["evaluate", str(pos), "--truth", str(truth), "--zones", str(zone_file(tmp_path)),
                 "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert "zone press: protective-onset recall 1/1 = 1.000, onset delay mean 0.200 s max 0.200 s" in text
    res = json.loads((out / "zones.json").read_text())
    assert res["zones"]["press"]["recall"] == 1.0
    states = (out / "zones_tracked" / "zone_states.csv").read_text().splitlines()
    assert len(states) == 1 + 50 and states[13].split(",")[3] == "protective"        # frame 12
    truth_states = np.array([r.split(",")[3] for r in (out / "zones_truth" / "zone_states.csv").read_text()
                            .splitlines()[1:]])
    assert list(np.flatnonzero(truth_states[5:] == "protective") + 5) == list(range(10, 25))


def test_zones_needs_truth_and_a_bad_zone_file_exits_3_before_any_report(tmp_path, capsys):
    pos, truth = write(tmp_path, walk(range(10, 20)), walk(range(12, 22)))
    z = zone_file(tmp_path)
    assert main(["evaluate", str(pos), "--landmarks", str(truth), "--zones", str(z)]) == 2
    z.write_text(z.read_text().replace("confidence: 0.95", "confidence: 95"))
    out = tmp_path / "eval"
    assert main(["evaluate", str(pos), "--truth", str(truth), "--zones", str(z), "-o", str(out)]) == 3
    assert "confidence: expected a number in (0.5, 1)" in capsys.readouterr().err and not out.exists()


def test_a_new_tracked_onset_inside_the_tail_is_a_false_trip(tmp_path):
    # truth protective 10-24 (tail (2.4, 2.9] s); tracked protective 12-26, clear at 27, near again at 28 (in the
    # tail, no truth cause): protective 28-33 (restart_delay 0.5 s after 2.9 s) -> 1 trip, false 30-33 = 0.4 s
    tracked = walk(range(12, 22))
    tracked[28] = NEAR
    pos, truth = write(tmp_path, walk(range(10, 20)), tracked)
    m = evaluate_zones(pos, truth, read_zones(zone_file(tmp_path)))["zones"]["press"]
    assert m["false_trips"] == 1 and m["false_protective_s"] == pytest.approx(0.4)
