"""The live zone consumer (occpos.app.zone_live): same decisions as the replay, fault causes, control, files."""

from __future__ import annotations

import csv
import json
import time
from pathlib import Path

import numpy as np
import pytest

from occpos.app.live import CameraStatus, LatencyRecorder, LiveFrame
from occpos.app.zone_live import ZoneLive
from occpos.config import ZonesConfig
from occpos.errors import InputError
from occpos.track.tracker import TrackOutput
from occpos.zones.decision import People
from occpos.zones.spec import read_zones
from occpos.zones.state import ZoneMonitor
from testkit import look_at_camera

# S = 2.0 * (0.25 + 0.5) + 0 = 1.5 m; warning band to 2.5 m; zone: the square [0, 2] x [0, 2] m
ZONES = """format: occpos-zones/1
approach_speed: 2.0
stop_time: 0.5
response_time: 0.25
intrusion: 0.0
confidence: 0.95
restart_delay: {restart}
max_age: 0.5
zones:
  - name: press
    polygon: [[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]]
    warning_margin: 1.0
  - name: far
    polygon: [[10.0, 0.0], [12.0, 0.0], [12.0, 2.0], [10.0, 2.0]]
    warning_margin: 0.5
"""


class Clock:
    def __init__(self, t: float = 1000.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


def zone_file(tmp_path: Path, restart: float = 0.0):
    p = tmp_path / "zones.yaml"
    p.write_text(ZONES.format(restart=restart))
    return read_zones(p)


def row(frame: int, t: float, tid: int, x: float, y: float, var: float = 0.01, predicted: bool = False):
    return TrackOutput(frame=frame, time=t, track_id=tid, x=x, y=y, z=0.0, cov=np.eye(2) * var, vx=0.0, vy=0.0,
                       speed=0.0, heading=0.0, state="standing", height=1.75, height_known=False, n_used=17,
                       predicted=predicted, method="wmean")


def live(tmp_path: Path, restart: float = 0.0, clock: Clock | None = None, **kw) -> ZoneLive:
    return ZoneLive(zone_file(tmp_path, restart), tmp_path / "out", kw.pop("cfg", ZonesConfig()),
                    clock=clock or Clock(), watchdog=False, **kw)


def frame(k: int, x: float, dt: float = 0.1, capture: float | None = None, cams=None) -> LiveFrame:
    t = k * dt
    return LiveFrame(frame=k, time=t, capture_time=capture, rows=[row(k, t, 1, x, 1.0)],
                     cameras=cams if cams is not None else [CameraStatus("cam")])


def read_out(folder: Path) -> tuple[list[dict], list[dict]]:
    events = [json.loads(line) for line in (folder / "events.jsonl").read_text().splitlines()]
    with open(folder / "zone_states.csv", newline="") as fh:
        return events, list(csv.DictReader(fh))


def test_same_states_as_the_monitor_replay(tmp_path):
    """A walk in and out of the zone: the live consumer decides exactly what ZoneMonitor.step decides."""
    zl = live(tmp_path, restart=0.3)
    mon = ZoneMonitor(zone_file(tmp_path, 0.3))
    xs = [6.0, 5.0, 4.0, 3.2, 2.5, 1.0, 2.5, 3.6, 4.3, 4.3, 4.3, 4.3, 4.3, 5.0, 5.0]
    for k, x in enumerate(xs):
        lf = frame(k, x)
        zl.update(lf)
        p = People(np.array([1]), np.array([[x, 1.0]]), np.eye(2)[None] * 0.01, np.array([False]))
        want = mon.step(k, lf.time, p)
        assert [d.state for d in zl.last.decisions] == [d.state for d in want.decisions]
        assert [(e.zone, e.state) for e in zl.last.events] == [(e.zone, e.state) for e in want.events]
    zl.close()
    events, states = read_out(tmp_path / "out")
    press = [s["state"] for s in states if s["zone"] == "press"]
    assert press[:3] == ["protective"] * 3  # starts in fault: the restart interlock holds for 0.3 s
    assert {"warning", "clear"} <= set(press) and press[-1] == "clear"
    assert events[-1]["reason"].startswith("stopped")  # closing leaves every zone in fault
    assert {e["zone"] for e in events if e["state"] == "fault"} == {"press", "far"}


def test_watchdog_turns_zones_to_fault_without_frames(tmp_path):
    clock = Clock()
    zl = live(tmp_path, clock=clock)
    zl.update(frame(0, 6.0, capture=clock.t))
    assert zl.view.zones[0].state == "clear"
    clock.t += 0.4
    zl.check()
    assert zl.view.zones[0].state == "clear"  # 0.4 s <= max_age
    clock.t += 0.2
    zl.check()
    assert [z.state for z in zl.view.zones] == ["fault", "fault"]
    ev = zl.recent_events[-1]
    assert ev.reason.startswith("stale: no data for more than max_age") and ev.decision_time == clock.t
    assert ev.capture_time == 1000.0
    zl.close()


def test_watchdog_thread_runs_every_half_max_age(tmp_path):
    zl = ZoneLive(zone_file(tmp_path), tmp_path / "out", ZonesConfig())  # real clock, real thread
    zl.update(LiveFrame(0, 0.0, time.time(), [row(0, 0.0, 1, 6.0, 1.0)], [CameraStatus("cam")]))
    assert zl.view.zones[0].state == "clear"
    time.sleep(1.0)  # max_age 0.5 s: the thread checks every 0.25 s
    assert zl.view.zones[0].state == "fault" and zl.view.seq >= 3
    zl.close()


def test_latency_over_budget_is_a_fault(tmp_path):
    clock = Clock()
    zl = live(tmp_path, clock=clock)
    zl.update(frame(0, 6.0, capture=clock.t - 0.1))
    assert zl.view.zones[0].state == "clear"
    zl.update(frame(1, 6.0, capture=clock.t - 0.3))  # budget = response_time = 0.25 s
    assert zl.view.zones[0].state == "fault"
    assert zl.recent_events[-1].reason.startswith("latency: the frame was decided 0.300 s")
    zl.close()


def test_measured_latency_p99_raises_separation(tmp_path):
    rec = LatencyRecorder()
    cfg = ZonesConfig(latency_min_frames=10, latency_budget=1.0)
    clock = Clock()
    zl = live(tmp_path, clock=clock, latency=rec, cfg=cfg)
    assert zl.separation_in_use() == pytest.approx(1.5)
    for _ in range(10):
        rec.add(0.45)
    clock.t += 1.0
    zl.update(frame(0, 6.0))
    assert zl.separation_in_use() == pytest.approx(2.0 * (0.45 + 0.5))  # K (p99 + stop_time)
    zl.close()
    (tmp_path / "b").mkdir()
    pinned = live(tmp_path / "b", latency=rec, cfg=ZonesConfig(measured_latency=False))
    pinned.update(frame(0, 6.0))
    assert pinned.separation_in_use() == pytest.approx(1.5)
    pinned.close()


def test_stale_covering_cameras_fault_their_zone(tmp_path):
    clock = Clock()
    zl = live(tmp_path, clock=clock)
    zl.update(frame(0, 6.0, cams=[CameraStatus("a", state="stale"), CameraStatus("b", last_time=clock.t)]))
    assert zl.view.zones[0].state == "clear"  # one covering camera is enough
    cams = [CameraStatus("a", state="stale"), CameraStatus("b", last_time=clock.t - 0.6)]
    zl.update(frame(1, 6.0, cams=cams))
    assert zl.view.zones[0].state == "fault" and "stale: no camera covering" in zl.recent_events[-1].reason
    zl.update(frame(2, 6.0, cams=[CameraStatus("a", last_time=clock.t)]))
    assert zl.view.zones[0].state == "clear"  # back (restart_delay 0)
    zl.close()


def test_coverage_fault_for_a_zone_out_of_view(tmp_path):
    """A camera at (1, -6, 4) m looking at the press zone sees its band; the far zone (x = 10..12 m) is partly
    out of its image: fault 'coverage' there only."""
    cam = look_at_camera([1.0, -6.0, 4.0], [1.0, 1.0, 0.0], size=(1920, 1080), name="cam")
    zl = live(tmp_path, cameras=[cam])
    cover = {c.zone: c.blind(1.5 + w)[0] for c, w in zip(zl.coverage, (1.0, 0.5), strict=True)}
    assert cover["press"] == 0.0 and cover["far"] > 0.1
    zl.update(frame(0, 6.0))
    assert [z.state for z in zl.view.zones] == ["clear", "fault"]
    assert zl.view.zones[1].reason.startswith("coverage: ") and zl.view.zones[0].reason.startswith("nearest")
    zl.close()


def test_backend_failure_and_close(tmp_path):
    zl = live(tmp_path)
    zl.update(frame(0, 6.0))
    zl.fault_all("backend: onnxruntime failed")
    zl.update(frame(1, 6.0))
    assert [z.state for z in zl.view.zones] == ["fault", "fault"]
    zl.close()
    zl.close()  # idempotent
    events, _ = read_out(tmp_path / "out")
    assert [e["reason"] for e in events if e["state"] == "fault"][-2:] == ["backend: onnxruntime failed"] * 2


def test_close_during_an_exception_says_backend(tmp_path):
    zl = live(tmp_path)
    zl.update(frame(0, 6.0))
    with pytest.raises(RuntimeError):
        try:
            raise RuntimeError("inference failed")
        finally:
            zl.close()
    events, _ = read_out(tmp_path / "out")
    assert events[-1]["reason"] == "backend: the job failed (RuntimeError: inference failed)"


def test_reset_interlock_and_active_set(tmp_path):
    zl = live(tmp_path, restart=10.0)
    zl.update(frame(0, 1.0))
    assert zl.view.zones[0].state == "protective"
    assert not zl.reset_interlock("press")  # somebody inside: refused
    zl.update(frame(1, 6.0))
    assert zl.view.zones[0].state == "protective"  # held by the interlock
    assert zl.reset_interlock("press")
    zl.update(frame(2, 6.0))
    assert zl.view.zones[0].state == "clear"
    with pytest.raises(InputError, match="not in"):
        zl.reset_interlock("nope")
    zl.set_active(["far"])
    view, last, recent = zl.snapshot()
    assert view is zl.view and last is zl.last and recent[-1] is zl.recent_events[-1]
    assert [z.state for z in zl.view.zones] == ["inactive", "protective"] and zl.view.active == ("far",)
    _, states = read_out(tmp_path / "out")
    assert states[-2]["state"] == "clear"  # the files keep the decided state of the inactive zone
    with pytest.raises(InputError, match="expected distinct names"):
        zl.set_active(["far", "nope"])
    zl.close()
