"""`occpos evaluate` end to end on small CSVs: reports, the summary line, one-line errors."""

from __future__ import annotations

import json

from occpos.cli import main

HEADER = "frame,time,track_id,x,y,z,cov_xx,cov_xy,cov_yy,vx,vy,speed,heading,state,height,height_known,n_used," \
         "predicted,method\n"


def positions(path, rows):
    lines = [HEADER] + [f"{f},{f * 0.1:.1f},{t},{x},{y},0,0.01,0,0.01,0,0,0,0,standing,1.8,true,13,false,wmean\n"
                        for f, t, x, y in rows]
    path.write_text("".join(lines))
    return path


def test_landmark_mode_with_visits(tmp_path, capsys):
    pos = positions(tmp_path / "positions.csv", [(f, 1, 1.1, 1.0) for f in range(25)] +
                    [(f, 1, 5.0, 5.2) for f in range(30, 55)])
    (tmp_path / "lm.csv").write_text("id,x,y,z\nA,1.0,1.0,0\nB,5.0,5.0,0\n")
    (tmp_path / "visits.csv").write_text("landmark,start_frame,end_frame\nA,0,24\nB,30,54\n")
    out = tmp_path / "rep"
    assert main(["evaluate", str(pos), "--landmarks", str(tmp_path / "lm.csv"), "--visits",
                 str(tmp_path / "visits.csv"), "-o", str(out)]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    # errors 0.1 (A) and 0.2 (B): mean 0.15, median 0.15, max 0.2
    assert lines[-1] == ("summary: visits=2 missing=0 mean_error=0.150m median_error=0.150m max_error=0.200m "
                         "mean_std=0.000m")
    assert lines[0].split()[:4] == ["ID", "x", "y", "|error|"]
    data = json.loads((out / "landmarks.json").read_text())
    assert [r["landmark"] for r in data["rows"]] == ["A", "B"]
    assert (out / "landmarks.md").read_text().count("| A |") == 1
    assert (out / "landmarks.png").stat().st_size > 1000


def test_landmark_mode_automatic(tmp_path, capsys):
    pos = positions(tmp_path / "p.csv", [(f, 3, 1.05, 1.0) for f in range(40)])
    (tmp_path / "lm.csv").write_text("id,x,y\nA,1.0,1.0\nB,5.0,5.0\n")
    assert main(["evaluate", str(pos), "--landmarks", str(tmp_path / "lm.csv")]) == 0
    out = capsys.readouterr().out
    assert "still period: track 3 frames 0-39" in out and "-> landmark A" in out
    assert out.strip().splitlines()[-1].startswith("summary: visits=1 missing=0 mean_error=0.050m")
    assert (tmp_path / "eval_p" / "landmarks.json").exists()  # the default report folder (issue 15)


def test_trajectory_mode(tmp_path, capsys):
    pos = positions(tmp_path / "p.csv", [(f, 1, 5.1, 1.0 + 0.1 * f) for f in range(40)])
    (tmp_path / "truth.csv").write_text("frame,id,x,y\n" + "".join(f"{f},9,5.0,{1.0 + 0.1 * f}\n"
                                                                   for f in range(40)))
    out = tmp_path / "rep"
    assert main(["evaluate", str(pos), "--truth", str(tmp_path / "truth.csv"), "--gate", "0.5",
                 "--frames", "0:39", "-o", str(out)]) == 0
    last = capsys.readouterr().out.strip().splitlines()[-1]
    # every frame matched at 0.1 m: MODA 1, MODP = 1 - 0.1/0.5 = 0.8
    assert last.startswith("summary: MODA=1.000 MODP=0.800 precision=1.000 recall=1.000 mean_error=0.100m")
    assert (out / "line_walk_9.png").exists() and (out / "trajectory.json").exists()
    assert json.loads((out / "trajectory.json").read_text())["IDF1"] == 1.0


def test_malformed_inputs(tmp_path, capsys):
    pos = positions(tmp_path / "p.csv", [(0, 1, 1.0, 1.0), (1, 1, 1.0, 1.0)])
    text = pos.read_text().splitlines()
    text[2] = text[2].replace(",1.0,1.0,", ",abc,1.0,", 1)
    bad = tmp_path / "bad.csv"
    bad.write_text("\n".join(text) + "\n")
    (tmp_path / "truth.csv").write_text("frame,id,x,y\n0,1,1.0,1.0\n")
    assert main(["evaluate", str(bad), "--truth", str(tmp_path / "truth.csv")]) == 3
    err = capsys.readouterr().err.strip()
    assert err == f"occpos: error: {bad}:3: x: expected a number, got 'abc'"
    (tmp_path / "t2.csv").write_text("frame,x,y\n0,1,1\n")
    assert main(["evaluate", str(pos), "--truth", str(tmp_path / "t2.csv")]) == 3
    assert "missing column(s) id" in capsys.readouterr().err
    (tmp_path / "lm.csv").write_text("id,x,y\nA,1,1\n")
    (tmp_path / "v.csv").write_text("landmark,start_frame,end_frame\nZ,0,1\n")
    assert main(["evaluate", str(pos), "--landmarks", str(tmp_path / "lm.csv"), "--visits",
                 str(tmp_path / "v.csv")]) == 3
    assert "v.csv:2: landmark: 'Z' is not in the landmarks file" in capsys.readouterr().err
    # option values and combinations are usage errors (exit 2, issue 17 item 13)
    assert main(["evaluate", str(pos), "--truth", str(tmp_path / "truth.csv"), "--frames", "5-9"]) == 2
    err = capsys.readouterr().err
    assert "--frames" in err and "expected A:B" in err
    assert main(["evaluate", str(pos)]) == 2
    assert "exactly one of --landmarks" in capsys.readouterr().err


def test_trajectory_mode_accepts_positions_without_a_time_column(tmp_path):
    """Issue 12 item 8: a trajectory CSV with frames but no time column is evaluated on the frames."""
    from occpos.cli import main

    pos = tmp_path / "pos.csv"
    pos.write_text("frame,track_id,x,y\n" + "".join(f"{f},1,{1.0 + 0.01 * f},2.0\n" for f in range(20)))
    truth = tmp_path / "truth.csv"
    truth.write_text("frame,id,x,y\n" + "".join(f"{f},7,{1.0 + 0.01 * f},2.05\n" for f in range(20)))
    assert main(["evaluate", str(pos), "--truth", str(truth), "-o", str(tmp_path / "ev")]) == 0
    res = json.loads((tmp_path / "ev" / "trajectory.json").read_text())
    assert res["recall"] == 1.0 and abs(res["mean_error"] - 0.05) < 1e-6
