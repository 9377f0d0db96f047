#!/usr/bin/env python
"""Per-frame cost of the zone layer (issue 14 target: < 1 ms for 20 people and 10 zones).

    python benchmarks/bench_zones.py [--people 20] [--zones 10] [--frames 5000] [--moving 0]

Times ``ZoneMonitor.step`` (geometry, separation rule, state machines, events) on random people walking over a
20 m x 20 m floor with random covariances, and separately the geometry alone; writing the files is not included
(it is a buffered write and a flush per frame). ``--moving N``: the first N zones are moving zones, placed at
every frame by a machine pose file (a 10 Hz pose track driving a circle; the pose lookup, interpolation and the
placement are then timed in the step). Prints median, p99 and max in microseconds. Nothing is kept.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from occpos.zones.decision import People
from occpos.zones.geometry import nearest
from occpos.zones.spec import read_zones
from occpos.zones.state import ZoneMonitor


def pose_file(folder: Path, n_frames: int) -> Path:
    """A 10 Hz machine pose track over the benchmark's frames: a 5 m circle around (10, 10) m, heading along it."""
    t = np.arange(n_frames + 1) * 0.1
    a = 0.05 * t
    rows = "".join(f"{ti:.3f},{10 + 5 * np.cos(ai):.4f},{10 + 5 * np.sin(ai):.4f},{ai + np.pi / 2:.4f}\n"
                   for ti, ai in zip(t, a, strict=True))
    path = folder / "pose.csv"
    path.write_text("time,x,y,heading\n" + rows)
    return path


def zone_file(folder: Path, n_zones: int, rng: np.random.Generator, n_moving: int = 0) -> Path:
    """n_zones polygons of 4-8 vertices (radius 0.5-2 m), star-shaped around their centre (one vertex per equal
    sector, so always simple), spread over the floor; the first n_moving around the machine's origin, moving
    with pose.csv."""
    lines = ["format: occpos-zones/1", "approach_speed: 1.6", "stop_time: 0.5", "response_time: 0.2",
             "intrusion: 0.0", "confidence: 0.95", "restart_delay: 2.0", "max_age: 0.5", "zones:"]
    for z in range(n_zones):
        n = int(rng.integers(4, 9))
        ang = (np.arange(n) + rng.uniform(0.0, 0.8, n)) * 2 * np.pi / n
        r = rng.uniform(0.5, 2.0, n)
        c = rng.uniform(2, 18, 2) if z >= n_moving else np.zeros(2)
        poly = np.c_[c[0] + r * np.cos(ang), c[1] + r * np.sin(ang)].round(3).tolist()
        lines += [f"  - name: z{z}", f"    polygon: {poly}", "    warning_margin: 1.0"]
        lines += ["    moving: {file: pose.csv}"] if z < n_moving else []
    path = folder / "zones.yaml"
    path.write_text("\n".join(lines) + "\n")
    return path


def people_frames(n_people: int, n_frames: int, rng: np.random.Generator) -> list[People]:
    xy = rng.uniform(0, 20, (n_people, 2))
    frames = []
    for _ in range(n_frames):
        xy = np.clip(xy + rng.normal(0, 0.1, xy.shape), 0, 20)
        a = rng.normal(0, 0.1, (n_people, 2, 2))
        cov = a @ np.swapaxes(a, 1, 2) + 1e-4 * np.eye(2)
        frames.append(People(np.arange(n_people), xy.copy(), cov, rng.random(n_people) < 0.1))
    return frames


def stats(us: np.ndarray) -> str:
    return f"median {np.median(us):.1f} us, p99 {np.percentile(us, 99):.1f} us, max {us.max():.1f} us"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--people", type=int, default=20)
    ap.add_argument("--zones", type=int, default=10)
    ap.add_argument("--frames", type=int, default=5000)
    ap.add_argument("--moving", type=int, default=0, help="how many of the zones move (pose file)")
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    with tempfile.TemporaryDirectory() as tmp:
        pose_file(Path(tmp), args.frames)
        zf = read_zones(zone_file(Path(tmp), args.zones, rng, args.moving))
    frames = people_frames(args.people, args.frames, rng)
    monitor = ZoneMonitor(zf)
    step_us, geo_us, n_events = np.empty(len(frames)), np.empty(len(frames)), 0
    for k, p in enumerate(frames):
        t0 = time.perf_counter()
        n_events += len(monitor.step(k, 0.1 * k, p).events)
        t1 = time.perf_counter()
        nearest(monitor.rule.polygons, p.xy)
        step_us[k], geo_us[k] = (t1 - t0) * 1e6, (time.perf_counter() - t1) * 1e6
    edges = sum(len(z.polygon) for z in zf.zones)
    print(f"{args.people} people, {args.zones} zones ({args.moving} moving, {edges} edges), "
          f"{args.frames} frames, {n_events} events")
    print(f"ZoneMonitor.step per frame: {stats(step_us)}  (target < 1000 us)")
    print(f"geometry alone per frame:   {stats(geo_us)}")


if __name__ == "__main__":
    main()
