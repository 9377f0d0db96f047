#!/usr/bin/env python
"""Per-frame cost of the live zone consumer of ``track`` / ``aggregate --zones`` (occpos.app.zone_live).

    python benchmarks/bench_zone_live.py [--people 20] [--zones 10] [--frames 3000] [--servers]

Times ``ZoneLive.update`` (rows -> People, fault causes, ZoneMonitor, events.jsonl + zone_states.csv written and
flushed, the new view handed to the outputs) on the people and zones of bench_zones.py, in a temporary folder;
``--servers`` also starts the OPC UA and Modbus servers on free loopback ports (their update only stores the
view; they write it into their nodes / answer requests from their own threads). Prints median, p99 and max in
microseconds. The watchdog thread is off (it runs every max_age / 2, not per frame).
"""

from __future__ import annotations

import argparse
import socket
import tempfile
import time
from pathlib import Path

import numpy as np

from bench_zones import people_frames, stats, zone_file
from occpos.app.live import CameraStatus, LiveFrame
from occpos.app.zone_live import ZoneLive
from occpos.config import ZonesConfig
from occpos.track.tracker import TrackOutput
from occpos.zones.spec import read_zones


def rows_of(k: int, people) -> list[TrackOutput]:
    return [TrackOutput(frame=k, time=0.1 * k, track_id=int(i), x=float(x), y=float(y), z=0.0, cov=c, vx=0.0,
                        vy=0.0, speed=0.0, heading=0.0, state="moving", height=1.75, height_known=False, n_used=17,
                        predicted=bool(p), method="wmean")
            for i, (x, y), c, p in zip(people.track_id, people.xy, people.cov, people.predicted, strict=True)]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--people", type=int, default=20)
    ap.add_argument("--zones", type=int, default=10)
    ap.add_argument("--frames", type=int, default=3000)
    ap.add_argument("--servers", action="store_true", help="also run the OPC UA and Modbus servers")
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    with tempfile.TemporaryDirectory() as tmp:
        zf = read_zones(zone_file(Path(tmp), args.zones, rng))
        frames = [LiveFrame(k, 0.1 * k, None, rows_of(k, p), [CameraStatus("cam")])
                  for k, p in enumerate(people_frames(args.people, args.frames, rng))]
        outputs: list = []
        if args.servers:
            from occpos.zones.modbus_server import ModbusZones
            from occpos.zones.opcua_server import OpcUaZones

            names = [z.name for z in zf.zones]
            outputs = [OpcUaZones(f"opc.tcp://127.0.0.1:{free_port()}", names, ZonesConfig()),
                       ModbusZones(f"127.0.0.1:{free_port()}", names)]
        zl = ZoneLive(zf, Path(tmp) / "out", ZonesConfig(), outputs=outputs, watchdog=False)
        us = np.empty(len(frames))
        for k, lf in enumerate(frames):
            t0 = time.perf_counter()
            zl.update(lf)
            us[k] = (time.perf_counter() - t0) * 1e6
        zl.close()
        n_events = sum(1 for _ in open(Path(tmp) / "out" / "events.jsonl"))
    print(f"{args.people} people, {args.zones} zones, {args.frames} frames, {n_events} events"
          f"{', OPC UA + Modbus servers running' if args.servers else ''}")
    print(f"ZoneLive.update per frame (files written and flushed): {stats(us)}  (target < 1000 us)")


if __name__ == "__main__":
    main()
