"""The soak test's 2-minute version (benchmarks/soak.py, issue 17): 4 nodes, an aggregator and an RTSP camera
through `occpos track` on a real Mosquitto, with a broker restart, a camera stall, a camera restart, a node
restart and a burst of bad messages; every criterion of the soak must pass (about 2.5 min of wall time)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))

from mqtt_broker import MOSQUITTO  # noqa: E402
from sources.rtsp_server import rtsp_unavailable  # noqa: E402


def test_two_minute_soak(tmp_path):
    if not Path(MOSQUITTO).exists():
        pytest.skip("mosquitto not installed (scripts/setup.sh installs it)")
    if rtsp_unavailable():
        pytest.skip(f"RTSP test server unavailable: {rtsp_unavailable()}")
    from soak import FAULT_ORDER, SoakConfig, run_soak

    r = run_soak(SoakConfig(minutes=2.0), tmp_path)
    failed = [c for c in r["criteria"] if not c["pass"]]
    assert not failed, (failed, str(tmp_path / "report.json"))
    # the run did what it claims: every fault injected, nodes published for the whole run, track ran throughout
    assert [f["name"] for f in r["faults"]] == list(FAULT_ORDER)
    expected = 120 * 10  # 2 min at 10 Hz per camera; a node ready after its start time skips what was due
    assert all(0.7 * expected <= m["delivered"] for m in r["messages"].values()), r["messages"]
    assert r["bad_messages"]["bad_time"] > 0 and r["aggregate"]["dropped"]["identity"] > 0
    assert r["track_messages_seen"] > 100
    judged = [v for v in r["rss"].values() if v["judged"]]
    assert {v["role"] for v in judged} == {"node", "aggregate", "track"}
