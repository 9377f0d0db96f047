"""Moving zones (machine pose by time, from a file or a real Mosquitto) and the ISO/TS 15066 separation, worked
by hand in metres."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import time

import numpy as np
import pytest
from zone_helpers import write_zones, zone_text

from occpos.cli import main
from occpos.errors import InputError
from occpos.zones.decision import People, SeparationRule
from occpos.zones.geometry import PolygonSet, nearest
from occpos.zones.motion import (
    TopicPoses,
    interpolate,
    parse_pose_message,
    parse_topic_url,
    place,
)
from occpos.zones.spec import read_zones

# ---------------------------------------------------------------- ISO/TS 15066: S_p = S_h + S_r + S_s + C + Z_r
# zone_helpers: K = 2 m/s, T_r = response_time = 0.25 s, T_s = stop_time = 0.5 s, C = 0: S_h = 2 * 0.75 = 1.5 m.


@pytest.mark.parametrize(("extra", "s_p"), [
    ("", 1.5),                                                   # ISO 13855 S only
    ("machine_speed: 1.0\n", 1.5 + 0.25 + 0.5),                  # S_r = 1 * 0.25, S_s = 1 * 0.5 (no braking)
    ("machine_speed: 1.0\nmachine_stop_distance: 0.125\n", 1.5 + 0.25 + 0.125),
    ("machine_speed: 1.0\nmachine_uncertainty: 0.25\n", 1.5 + 0.25 + 0.5 + 0.25),
    ("machine_stop_distance: 0.25\n", 1.5 + 0.25),                 # a stopping distance without a speed
])
def test_protective_separation_distance_by_hand(tmp_path, extra, s_p):
    zf = read_zones(write_zones(tmp_path, zone_text() + extra))
    assert zf.separation == 1.5 and zf.separations.tolist() == [pytest.approx(s_p)]


def test_a_zone_machine_speed_overrides_the_file_and_moves_the_decision(tmp_path):
    text = zone_text().replace("    warning_margin", "    machine_speed: 2.0\n    warning_margin")
    zf = read_zones(write_zones(tmp_path, text + "machine_speed: 1.0\n"))
    assert zf.separations[0] == pytest.approx(1.5 + 2.0 * 0.25 + 2.0 * 0.5)   # 3.0 m
    # square [0, 2]^2: a person at x = 4.9 (d = 2.9 <= 3.0) is protective, at x = 5.1 (d = 3.1) only warning
    two = People(np.array([1, 2]), np.array([[4.9, 1.0], [5.1, 1.0]]), np.zeros((2, 2, 2)), np.zeros(2, bool))
    one = People(np.array([2]), np.array([[5.1, 1.0]]), np.zeros((1, 2, 2)), np.zeros(1, bool))
    rule = SeparationRule(zf)
    assert rule.measure(two).margin[:, 0] == pytest.approx([-0.1, 0.1])
    assert rule.measure(two).raw == ["protective"] and rule.measure(one).raw == ["warning"]
    # the same people with the file's ISO 13855 S = 1.5 m: both beyond S + warning_margin = 2.5 m
    assert SeparationRule(read_zones(write_zones(tmp_path))).measure(two).raw == ["clear"]


# ---------------------------------------------------------------- placement and interpolation
def test_place_rotates_then_translates():
    local = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 1.0]])
    world = place(local, np.array([10.0, 5.0, math.pi / 2]))        # x forward -> world +y
    assert world == pytest.approx(np.array([[10.0, 5.0], [10.0, 7.0], [9.0, 7.0]]))


def test_placed_polygon_set_gives_the_distances_of_the_placed_polygons():
    rng = np.random.default_rng(3)
    polys = [np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [0.0, 1.0]]), np.array([[0.0, 0.0], [1.0, 0.0],
                                                                                  [0.0, 1.5]])]
    poses = np.array([[3.0, -1.0, 0.7], [-2.0, 4.0, -2.5]])
    moved = PolygonSet.from_polygons(polys).placed(poses)
    direct = PolygonSet.from_polygons([place(p, q) for p, q in zip(polys, poses, strict=True)])
    pts = rng.uniform(-6, 8, (200, 2))
    a, b = nearest(moved, pts), nearest(direct, pts)
    assert np.allclose(a.d, b.d) and np.allclose(np.nan_to_num(a.u), np.nan_to_num(b.u))


def test_heading_interpolates_the_short_way_round():
    times, poses = np.array([0.0, 1.0]), np.array([[0.0, 0.0, 3.0], [2.0, 4.0, -3.0]])
    p = interpolate(times, poses, 0.5)
    assert p[:2] == pytest.approx([1.0, 2.0])
    assert abs(math.remainder(p[2] - math.pi, 2 * math.pi)) < 1e-12   # through pi, not through 0


def _pose_file(tmp_path, rows):
    path = tmp_path / "pose.csv"
    path.write_text("time,x,y,heading\n" + "".join(f"{t},{x},{y},{h}\n" for t, x, y, h in rows))
    return path


def _moving_zones(tmp_path, moving: str, **kw):
    text = zone_text(**kw).replace("    warning_margin", f"    moving: {moving}\n    warning_margin")
    return write_zones(tmp_path, text)


def test_a_moving_zone_is_placed_at_the_frame_time_and_fault_outside_the_pose_file(tmp_path):
    # square [0, 2]^2 in the machine frame; machine at x = 10 until t = 1, then driving to x = 20 at t = 2
    _pose_file(tmp_path, [(0.0, 10.0, 0.0, 0.0), (1.0, 10.0, 0.0, 0.0), (2.0, 20.0, 0.0, 0.0)])
    zones = _moving_zones(tmp_path, "{file: pose.csv}", max_age=2.0)
    pos = tmp_path / "positions.csv"
    # person at (16, 1): d = 4 from the zone at x 10..12 (t = 0.5, clear: S + w = 2.5), inside at t = 1.5 (zone
    # at 15..17), fault at t = 2.5 (no pose after 2 s)
    pos.write_text("frame,time,track_id,x,y,cov_xx,cov_xy,cov_yy\n0,0.5,1,16,1,0,0,0\n1,1.5,1,16,1,0,0,0\n"
                   "2,2.5,1,16,1,0,0,0\n")
    out = tmp_path / "out"
    assert main(["zones", "check", str(pos), "--zones", str(zones), "-o", str(out)]) == 0
    states = [r.split(",")[3] for r in (out / "zone_states.csv").read_text().splitlines()[1:]]
    events = [json.loads(x) for x in (out / "events.jsonl").read_text().splitlines()]
    assert states == ["clear", "protective", "fault"]        # restart_delay 0: no start-up interlock
    assert events[-1]["state"] == "fault" and events[-1]["reason"].startswith("machine pose: frame time 2.500 s")


def test_the_rule_places_the_zone_by_the_pose_at_the_frame_time(tmp_path):
    _pose_file(tmp_path, [(0.0, 10.0, 0.0, 0.0), (1.0, 10.0, 0.0, 0.0), (2.0, 20.0, 0.0, 0.0)])
    rule = SeparationRule(read_zones(_moving_zones(tmp_path, "{file: pose.csv}")))
    people = People(np.array([1]), np.array([[16.0, 1.0]]), np.zeros((1, 2, 2)), np.zeros(1, bool))
    assert rule.measure(people, 0.5).raw == ["clear"] and rule.measure(people, 1.5).raw == ["protective"]
    m = rule.measure(people, 2.5)
    assert m.raw == ["fault"] and math.isnan(m.min_margin[0]) and m.worst[0] == -1


@pytest.mark.parametrize(("rows", "message"), [
    ([(0.0, 1.0, 2.0, 0.0), (0.0, 1.0, 2.0, 0.0)], "pose.csv:3: time: expected a time after the previous"),
    ([(0.0, 1e5, 2.0, 0.0)], "pose.csv:2: x: expected |x| <= 10000 (m)"),
    ([(0.0, "nan", 2.0, 0.0)], "pose.csv:2: x: expected"),
])
def test_a_bad_pose_file_names_file_line_and_column(tmp_path, rows, message):
    _pose_file(tmp_path, rows)
    with pytest.raises(InputError, match=message.replace("|", r"\|").replace("(", r"\(").replace(")", r"\)")):
        read_zones(_moving_zones(tmp_path, "{file: pose.csv}"))


def test_the_cli_exits_3_on_a_bad_pose_file(tmp_path, capsys):
    _pose_file(tmp_path, [(0.0, 1.0, "north", 0.0)])
    zones = _moving_zones(tmp_path, "{file: pose.csv}")
    pos = tmp_path / "positions.csv"
    pos.write_text("frame,time,track_id,x,y,cov_xx,cov_xy,cov_yy\n0,0.5,1,16,1,0,0,0\n")
    assert main(["zones", "check", str(pos), "--zones", str(zones), "-o", str(tmp_path / "o")]) == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "pose.csv:2: y:" in err[0]


# ---------------------------------------------------------------- the MQTT pose source
@pytest.mark.parametrize(("payload", "why"), [
    (b"x" * 2000, "payload of 2000 bytes"),
    (b"\xff\xfe", "not JSON"),
    (b"[1, 2]", "not a JSON object"),
    (b'{"time": 1, "x": 1, "y": 2}', "heading: expected"),
    (b'{"time": 1, "x": true, "y": 2, "heading": 0}', "x: expected"),
    (b'{"time": 1, "x": 1e9, "y": 2, "heading": 0}', "x: expected"),
    (b'{"time": -1, "x": 1, "y": 2, "heading": 0}', "time: expected >= 0"),
    (b'{"time": 1, "x": NaN, "y": 2, "heading": 0}', "x: expected"),
])
def test_untrusted_pose_messages_are_refused(payload, why):
    assert why in parse_pose_message(payload)


def test_topic_poses_interpolate_hold_for_max_age_then_go_stale():
    src = TopicPoses(parse_topic_url("mqtt://127.0.0.1:1/m/press/pose", "t"), max_age=0.5)
    assert src.pose_at(0.0)[1].startswith("machine pose: nothing received")
    for t, x in ((10.0, 0.0), (10.2, 2.0), (10.1, 5.0)):             # the last one is out of order: dropped
        src.on_payload(json.dumps({"time": t, "x": x, "y": 1.0, "heading": 0.0}).encode())
    assert src.rejected == 1
    assert src.pose_at(10.1)[0][:2] == pytest.approx([1.0, 1.0])
    assert src.pose_at(10.7)[0][:2] == pytest.approx([2.0, 1.0])      # held 0.5 s after the newest
    assert "stale" in src.pose_at(10.71)[1] and "before the oldest" in src.pose_at(9.0)[1]


@pytest.mark.skipif(shutil.which("mosquitto_pub") is None, reason="needs mosquitto_pub")
def test_a_real_broker_delivers_poses_to_the_moving_zone(tmp_path, broker):
    url = f"{broker.url}/machines/press/pose"
    zf = read_zones(_moving_zones(tmp_path, f"{{topic: '{url}'}}", max_age=1.0))
    rule = SeparationRule(zf)
    src = rule.moving[0]
    assert isinstance(src, TopicPoses)
    try:
        deadline = time.monotonic() + 10.0
        while not src.client.is_connected() and time.monotonic() < deadline:
            time.sleep(0.05)
        for t, x in ((100.0, 10.0), (101.0, 20.0)):
            subprocess.run(["mosquitto_pub", "-h", "127.0.0.1", "-p", str(broker.port), "-t",
                            "machines/press/pose", "-m", json.dumps({"time": t, "x": x, "y": 0, "heading": 0})],
                           check=True, timeout=10)
        subprocess.run(["mosquitto_pub", "-h", "127.0.0.1", "-p", str(broker.port), "-t", "machines/press/pose",
                        "-m", "{not json"], check=True, timeout=10)
        while src.rejected < 1 and time.monotonic() < deadline:
            time.sleep(0.05)
        people = People(np.array([1]), np.array([[16.0, 1.0]]), np.zeros((1, 2, 2)), np.zeros(1, bool))
        assert rule.measure(people, 100.5).raw == ["protective"]          # zone at x = 15..17 at t = 100.5
        assert rule.measure(people, 100.0).raw == ["clear"]               # zone at 10..12: d = 4 m
        assert rule.measure(people, 102.5).faults[0].startswith("machine pose: stale")
        assert src.rejected == 1
    finally:
        src.stop()


def test_after_a_pose_fault_the_zone_goes_through_the_restart_interlock(tmp_path):
    """Topic zone, max_age 0.5 s, restart_delay 0.5 s: no pose -> fault; poses again -> protective (interlock)
    until clear has held 0.5 s; a stale topic -> fault again."""
    from occpos.zones.state import ZoneMonitor

    zf = read_zones(_moving_zones(tmp_path, "{topic: 'mqtt://127.0.0.1:1/m/pose'}", restart_delay=0.5))
    monitor = ZoneMonitor(zf)
    src = monitor.rule.moving[0]
    src.stop()                                                    # no broker here: payloads are fed directly
    far = People(np.array([1]), np.array([[30.0, 0.0]]), np.zeros((1, 2, 2)), np.zeros(1, bool))
    first = monitor.step(0, 10.0, far)
    assert first.decisions[0].state == "fault" and first.events == []   # it starts in fault: no change
    assert monitor.rule.measure(far, 10.0).faults[0].startswith("machine pose: nothing received")
    states = []
    for k in range(1, 8):
        t = 10.0 + 0.1 * k
        src.on_payload(json.dumps({"time": t - 0.05, "x": 0.0, "y": 0.0, "heading": 0.0}).encode())
        states.append(monitor.step(k, t, far).decisions[0].state)
    assert states == ["protective"] * 5 + ["clear"] * 2             # clear from 10.1 s, held 0.5 s at 10.6 s
    assert monitor.step(8, 10.9, far).decisions[0].state == "clear"   # newest pose 10.65 s: held
    stale = monitor.step(9, 11.2, far)                               # 0.55 s after it > max_age
    assert stale.decisions[0].state == "fault" and stale.events[-1].reason.startswith("machine pose: stale")
