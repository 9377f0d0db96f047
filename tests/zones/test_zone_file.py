"""The zone file ``format: occpos-zones/1``: the issue's example reads; every bad value is one line naming the file
and the key."""

from __future__ import annotations

import numpy as np
import pytest
from zone_helpers import write_positions, write_zones, zone_text

from occpos.cli import main
from occpos.errors import InputError
from occpos.zones.spec import read_zones

ISSUE_EXAMPLE = """\
format: occpos-zones/1
approach_speed: 1.6        # K, m/s (ISO 13855 walking approach)
stop_time: 0.5             # machine stopping time, s
response_time: 0.2         # occpos response time, s
intrusion: 0.0             # C, m
confidence: 0.95           # one-sided: Z = Phi^-1(confidence) * sigma_d
restart_delay: 2.0         # s a zone must stay below protective before it may leave it
max_age: 0.5               # s without fresh data for a zone -> fault
zones:
  - name: press
    polygon: [[1.0, 2.0], [3.0, 2.0], [3.0, 4.0], [1.0, 4.0]]   # hazard area, world metres, z ignored
    warning_margin: 1.0    # m beyond the protective distance
"""


def test_the_issue_example_reads_with_iso_13855_separation(tmp_path):
    zf = read_zones(write_zones(tmp_path, ISSUE_EXAMPLE))
    assert zf.separation == pytest.approx(1.6 * 0.7)      # S = K (response_time + stop_time) + C = 1.12 m
    assert zf.z_factor == pytest.approx(1.6448536269514722)
    (z,) = zf.zones
    assert z.name == "press" and z.warning_margin == 1.0 and z.polygon.shape == (4, 2)
    assert np.array_equal(z.polygon[2], [3.0, 4.0])


def test_a_vertex_may_carry_z_which_is_ignored(tmp_path):
    zf = read_zones(write_zones(tmp_path, polygon=[[0, 0, 5], [1, 0, 5], [0, 1, 5]]))
    assert zf.zones[0].polygon.tolist() == [[0, 0], [1, 0], [0, 1]]


BAD = [
    ({"approach_speed": 0}, "approach_speed: expected a number in (0, 20] m/s"),
    ({"approach_speed": 1600}, "approach_speed"),                       # mm/s
    ({"stop_time": -0.1}, "stop_time: expected a number in [0, 60] s"),
    ({"response_time": ".nan"}, "response_time"),
    ({"response_time": "true"}, "response_time"),
    ({"intrusion": 850}, "intrusion: expected a number in [0, 10] m"),
    ({"confidence": 0.5}, "confidence: expected a number in (0.5, 1)"),
    ({"confidence": 1.0}, "confidence"),
    ({"restart_delay": -1}, "restart_delay"),
    ({"max_age": 0}, "max_age: expected a number in (0, 60] s"),
    ({"max_age": "'0.5'"}, "max_age"),
    ({"warning_margin": -0.5}, "zones[0].warning_margin: expected a number in [0, 100] m"),
    ({"polygon": [[0, 0], [1, 0]]}, "zones[0].polygon: expected a list of at least 3 vertices"),
    ({"polygon": "[[0, 0], [1, 0], [.inf, 1]]"}, "zones[0].polygon[2]: expected a vertex"),
    ({"polygon": [[0, 0], [1, 0], [1]]}, "zones[0].polygon[2]: expected a vertex"),
    ({"polygon": [[0, 0], [1, 1], [2, 2]]}, "zero area"),
    ({"polygon": [[0, 0], [1, 0], [1, 0], [0, 1]]}, "vertices 1 and 2 are the same point"),
    ({"polygon": [[0, 0], [2, 2], [2, 0], [0, 2]]}, "edges 0 and 2 cross"),     # a bow tie
    ({"name": "'a b'"}, "zones[0].name"),
]


@pytest.mark.parametrize(("change", "message"), BAD, ids=[m for _, m in BAD])
def test_a_bad_value_names_the_file_and_key(tmp_path, change, message):
    path = write_zones(tmp_path, **change)
    with pytest.raises(InputError) as err:
        read_zones(path)
    text = str(err.value)
    assert text.startswith(f"{path}: ") and message in text and "\n" not in text


@pytest.mark.parametrize(("text", "message"), [
    (zone_text().replace("format: occpos-zones/1", "format: occpos-zones/2"), "format: expected 'occpos-zones/1'"),
    (zone_text() + "speed: 3\n", "top level: unknown key(s) speed"),
    (zone_text().replace("    warning_margin", "    colour: red\n    warning_margin"), "zones[0]: unknown key(s)"),
    (zone_text().replace("    warning_margin", "    moving: {topic: http://host/x}\n    warning_margin"),
     "zones[0].moving.topic: expected mqtt://host[:port]/a/topic"),
    (zone_text().replace("    warning_margin", "    moving: {file: a.csv, topic: mqtt://h/t}\n    warning_margin"),
     "zones[0].moving: expected {file: pose.csv} or {topic: mqtt://host/a/topic}"),
    (zone_text() + "machine_speed: 1600\n", "machine_speed: expected a number in [0, 20] m/s"),
    (zone_text().replace("stop_time: 0.5\n", ""), "top level: missing key(s) stop_time"),
    (zone_text() + zone_text().split("zones:\n")[1], "zones: name(s) press given twice"),
    ("format: occpos-zones/1\n[1, 2]\n", "not valid YAML"),
    ("- 1\n", "top level: expected a mapping"),
])
def test_a_bad_structure_names_the_file_and_key(tmp_path, text, message):
    path = write_zones(tmp_path, text)
    with pytest.raises(InputError) as err:
        read_zones(path)
    assert str(err.value).startswith(str(path)) and message in str(err.value)


def test_the_cli_exits_3_with_one_line_and_writes_nothing(tmp_path, capsys):
    zones = write_zones(tmp_path, confidence=0.4)
    pos = write_positions(tmp_path, [(0, 0.0, 1, 5.0, 5.0)])
    assert main(["zones", "check", str(pos), "--zones", str(zones), "-o", str(tmp_path / "out")]) == 3
    err = capsys.readouterr().err.strip()
    assert err.startswith("occpos: error: ") and "confidence" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(("header", "row", "message"), [
    ("frame,time,track_id,x,y", "0,0.0,1,5,5", "needs columns cov_xx, cov_xy, cov_yy"),
    ("frame,time,track_id,x,y,cov_xx,cov_xy,cov_yy", "0,0.0,1,5,5,0.1,,0.1", "expected finite m^2"),
    ("frame,time,track_id,x,y,cov_xx,cov_xy,cov_yy", "0,0.0,1,5,5,0.1,0.2,0.1", "positive semi-definite"),
    ("frame,time,track_id,x,y,cov_xx,cov_xy,cov_yy", "0,0.0,1,5,5,-0.1,0,0.1", "positive semi-definite"),
])
def test_positions_without_an_honest_covariance_are_refused(tmp_path, capsys, header, row, message):
    pos = tmp_path / "p.csv"
    pos.write_text(f"{header}\n{row}\n", encoding="utf-8")
    zones = write_zones(tmp_path)
    assert main(["zones", "check", str(pos), "--zones", str(zones), "-o", str(tmp_path / "out")]) == 3
    err = capsys.readouterr().err
    assert str(pos) in err and message in err


def test_time_going_backwards_or_split_within_a_frame_is_refused(tmp_path, capsys):
    zones = write_zones(tmp_path)
    for rows, message in (([(0, 1.0, 1, 5.0, 5.0), (1, 0.5, 1, 5.0, 5.0)], "before the previous frame"),
                          ([(0, 1.0, 1, 5.0, 5.0), (0, 1.5, 2, 5.0, 5.0)], "rows give different times")):
        pos = write_positions(tmp_path, rows)
        assert main(["zones", "check", str(pos), "--zones", str(zones), "-o", str(tmp_path / "o"),
                     "--overwrite"]) == 3
        assert message in capsys.readouterr().err


def test_help_says_occpos_is_not_a_safety_device(capsys):
    for argv in (["zones", "--help"], ["zones", "check", "--help"]):
        assert main(argv) == 0
    out = " ".join(capsys.readouterr().out.split())
    assert out.count("not a safety-rated device") >= 2 and "no PL/SIL" in out
    assert "safety function belongs to certified devices" in out
