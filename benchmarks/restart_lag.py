#!/usr/bin/env python
"""Aggregator lag after broker restarts (issue 17 soak follow-up): a focused, few-minute reproduction.

A real Mosquitto with persistence, ``--cameras`` ``occpos publish --loop 0`` nodes (live clock, QoS 1, the soak's
simulated scene) and one ``occpos aggregate --session lag``; the broker is restarted ``--restarts`` times (down
``--down`` s, every ``--every`` s). A monitor subscriber (clean session, fast reconnect) records every message's
capture time, send time and arrival; the aggregator's positions.csv is tailed. Printed per restart:

- ``lag``: median of (row written - row capture time) over the ``--every`` s before the restart (and at the end);
- ``recovery``: restart end -> first row captured after it;
- per camera at the monitor: median (arrival - capture time) and (arrival - send time) in the same span, and how
  many messages older than ``--stale`` s arrived (the nodes' backlog).

  python benchmarks/restart_lag.py [--restarts 3] [--down 8] [--every 30] [--cameras 3] [--node-config Y] [-o J]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import signal
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "benchmarks"))

from fuse_helpers import crossing_scene, write_scene  # noqa: E402
from mqtt_broker import Broker  # noqa: E402
from soak import LOOP_S, RowMonitor, occpos, open_session  # noqa: E402


class MessageMonitor(threading.Thread):
    """(arrival, camera, capture time, send time) of every message on occpos/+/people."""

    def __init__(self, url: str, stop: threading.Event) -> None:
        super().__init__(daemon=True)
        from occpos.config import Config
        from occpos.fuse.mqtt import Subscriber

        mq = dataclasses.replace(Config().mqtt, reconnect_min=0.1, reconnect_max=0.5)
        self.sub = Subscriber(url, "occpos/+/people", mq, name="lag-monitor")
        self.stop_event = stop
        self.items: list[tuple[float, str, float, float]] = []

    def run(self) -> None:
        from occpos.fuse.messages import MessageError, decode_estimates

        while not self.stop_event.is_set():
            for item in self.sub.get_batch(timeout=0.2):
                try:
                    m = decode_estimates(item.payload)
                except MessageError:
                    continue
                self.items.append((item.received, m.camera, m.time, m.sent))
        self.sub.close()


def _median(xs: list[float]) -> float:
    return round(statistics.median(xs), 2) if xs else float("nan")


def span_report(rows: list, msgs: list, a: float, b: float, stale: float) -> dict:
    """Row lag and per-camera message delays (s) of what arrived in wall clock [a, b)."""
    out: dict = {"lag": _median([w - t for w, t in rows if a <= w < b]), "cameras": {}}
    for cam in sorted({m[1] for m in msgs}):
        ms = [m for m in msgs if m[1] == cam and a <= m[0] < b]
        out["cameras"][cam] = {"capture_age": _median([r - t for r, _, t, _ in ms]),
                               "send_age": _median([r - s for r, _, _, s in ms]),
                               "stale": sum(r - t > stale for r, _, t, _ in ms), "n": len(ms)}
    return out


def run(args: argparse.Namespace, workdir: Path) -> dict:
    logs = workdir / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    cams, kps, _ = write_scene(crossing_scene(args.cameras, duration=LOOP_S, fps=10.0), workdir / "scene")
    (workdir / "broker").mkdir(exist_ok=True)
    broker = Broker(workdir / "broker", auth=False, persistent=True)
    broker.start()
    open_session(broker.url)  # the soak's session name: the broker keeps what arrives before the aggregator
    stop = threading.Event()
    mon = MessageMonitor(broker.url, stop)
    mon.start()
    names = ",".join(f"c{k + 1}" for k in range(args.cameras))
    node_cfg = ["--config", str(args.node_config)] if args.node_config else []
    agg_cfg = ["--config", str(args.aggregate_config)] if args.aggregate_config else []
    agg = occpos(["aggregate", "--broker", broker.url, "--topic", "occpos/+/people", "-o", str(workdir / "agg"),
                  "--session", "soak", "--fps", "10", "--cameras", names, "--quiet", *agg_cfg],
                 "aggregate", "aggregate", logs)
    start_at = time.time() + args.startup
    total = args.warmup + args.restarts * args.every + args.every
    nodes = [occpos(["publish", "--camera", str(cams[k]), "--keypoints", str(kps[k]), "--broker", broker.url,
                     "--loop", "0", "--duration", f"{total:.1f}", "--no-keypoints", "--start-at", f"{start_at:.3f}",
                     "--catch-up", *node_cfg], f"c{k + 1}", "node", logs) for k in range(args.cameras)]
    rows = RowMonitor(workdir / "agg" / "positions.csv", stop)
    rows.start()
    restarts = []
    time.sleep(max(0.0, start_at + args.warmup - time.time()))
    for _ in range(args.restarts):
        time.sleep(max(0.0, start_at + args.warmup + len(restarts) * args.every - time.time()))
        t0 = time.time()
        broker.restart(down_s=args.down)
        restarts.append((t0, time.time()))
    end = start_at + total
    time.sleep(max(0.0, end - time.time()))
    for n in nodes:
        n.popen.wait(60)
    time.sleep(3.0)
    agg.popen.send_signal(signal.SIGINT)
    agg.popen.wait(60)
    stop.set()
    mon.join(5)
    rows.join(5)
    broker.stop()
    rs = [(w, t) for w, t, _ in rows.rows]
    (workdir / "raw.json").write_text(json.dumps({"rows": rs, "messages": mon.items, "restarts": restarts}))
    spans = []
    bounds = [start_at + 5.0] + [r[0] for r in restarts] + [end]
    for k in range(len(bounds) - 1):
        a, b = bounds[k] if k == 0 else restarts[k - 1][1], bounds[k + 1]
        rep = span_report(rs, mon.items, a, b, args.stale)
        if k:
            up = restarts[k - 1][1]
            first = next((w for w, t in rs if t > up and w >= up), float("nan"))
            rep["recovery"] = round(first - up, 2)
        spans.append(rep)
    summary = json.loads((workdir / "agg" / "summary.json").read_text())
    return {"settings": vars(args), "spans": spans, "sync": summary.get("sync"),
            "nodes": [n.stdout.read_text().strip() for n in nodes], "aggregate_exit": agg.popen.returncode}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--restarts", type=int, default=3)
    ap.add_argument("--down", type=float, default=8.0, help="s the broker is down each time")
    ap.add_argument("--every", type=float, default=30.0, help="s between restarts")
    ap.add_argument("--warmup", type=float, default=20.0)
    ap.add_argument("--startup", type=float, default=12.0, help="s from launch to the nodes' first frame")
    ap.add_argument("--cameras", type=int, default=3)
    ap.add_argument("--stale", type=float, default=2.0, help="s: a message older than this on arrival is stale")
    ap.add_argument("--workdir", type=Path)
    ap.add_argument("-o", "--output", type=Path)
    ap.add_argument("--node-config", type=Path, help="occpos config YAML of the nodes (e.g. mqtt.max_backlog_age)")
    ap.add_argument("--aggregate-config", type=Path, help="occpos config YAML of the aggregator")
    args = ap.parse_args(argv)
    workdir = args.workdir or Path(tempfile.mkdtemp(prefix="occpos-lag-"))
    args.workdir = str(workdir)
    r = run(args, workdir)
    for k, s in enumerate(r["spans"]):
        head = "before restart 1" if k == 0 else f"after restart {k}"
        rec = f", recovery {s['recovery']} s" if "recovery" in s else ""
        print(f"{head}: row lag {s['lag']} s{rec}")
        for cam, c in s["cameras"].items():
            print(f"    {cam}: capture age {c['capture_age']} s, send age {c['send_age']} s, "
                  f"{c['stale']} of {c['n']} stale")
    if args.output:
        args.output.write_text(json.dumps(r, indent=1, default=str))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
