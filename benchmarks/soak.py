#!/usr/bin/env python
"""Soak test of the live system (issue 17): hours of simulated live input with faults on a schedule.

What runs (every occpos process is the real CLI, ``python -m occpos.cli``, in its own process):

- a real Mosquitto with persistence (tests/mqtt_broker.py ``Broker``), started by this script;
- 4 edge nodes ``occpos publish --loop 0 --duration S`` of a simulated 4-camera scene (tests/fuse_helpers.py
  ``crossing_scene``: two people crossing, looped; frame numbers and times keep increasing), live clock, QoS 1;
- one ``occpos aggregate --session soak`` (QoS 1, persistent session: the broker keeps its messages across a
  restart) on ``occpos/+/people``;
- an RTSP camera (GStreamer test server, tests/sources/rtsp_server.py: a live moving test pattern, small frames,
  low frame rate) through ``occpos track rtsp://... --publish`` (the pose model on every frame); its per-frame
  messages go to ``occpos/soak/rtsp``, which the aggregator does not subscribe to, and a monitor of this script
  reads them (the pattern has no people: track writes no positions rows, its messages are its heartbeat).

Faults, in cycles (one per 10 minutes of run, at least one), after a warm-up (``--warmup``, share of the run):
broker restart (down ``broker_down_s``), camera stall (the RTSP server SIGSTOPped for ``stall_s``, longer than the
source's 5 s read timeout), camera restart (RTSP server killed and started again on its port), node restart (the
process of the last camera ends and a new one starts: its frame numbers begin at 0 again), and a burst of bad
messages on the nodes' topics (times 1e12 / 1e308 / in the past, forged camera ids, garbage JSON, oversize).

Reported (printed, and as JSON with ``-o``), each with PASS/FAIL where it is a criterion:

- RSS of every occpos process over time (``/proc/PID/status`` VmRSS): after each process's warm-up its peak
  must stay within ``--rss-tolerance`` (10 %) of its level just after the warm-up;
- messages lost: per camera, acknowledged by the nodes (their ``delivered`` count) minus taken in by the
  aggregator's synchroniser (``sync.pushed``: duplicates are not counted there, so a QoS 1 redelivery is not
  taken for a received message and a restarted node's frames dropped as duplicates show as lost): must be 0;
- the bad messages: counted as malformed / oversized / bad_time / identity exactly as many as were sent (so
  none was fused); the node restart counted in ``sync.restarts`` of its camera only;
- recovery times: fault end -> first aggregator positions row with a later capture time (for a node restart: a
  row of that camera) and -> first track message captured after it; each within ``--max-recovery`` s;
- exit codes: nodes 0 (they end by their ``--duration``), aggregator and track 130 (stopped by this script with
  SIGINT at the end: interrupted, every output complete, summary.json written).

The exit code is 0 when every criterion passes, 1 otherwise. Timings depend on the machine's load: say so.

  python benchmarks/soak.py [--minutes 60] [-o soak.json] [--workdir DIR]

The orchestration is importable (:func:`run_soak`): tests/app/test_soak.py runs a 2-minute version in CI.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))  # the test helpers: Mosquitto, the RTSP server, the simulated scene

from fuse_helpers import crossing_scene, write_scene  # noqa: E402
from mqtt_broker import Broker  # noqa: E402
from sources.rtsp_server import RtspServer, rtsp_unavailable  # noqa: E402

TRACK_TOPIC = "occpos/soak/rtsp"
EXPECTED_CODES = {"node": 0, "aggregate": 130, "track": 130}  # the services are stopped with SIGINT
DRAIN_S = 3.0  # s between the nodes' end and stopping the services (the last messages)
LOOP_S = 8.0  # s, the simulated scene, looped by the nodes
NODE_STARTUP_S = 6.0  # s from launching a restarted node to its first frame
STARTUP_S = 15.0  # s from launching the processes to the nodes' first frame (a node ready later skips what was due)
# s after a process starts before its RSS is judged: start-up under load (measured: the aggregator subscribed
# 28-33 s after launch on the loaded 2-core machine)
MIN_WARMUP_S = 45.0


@dataclass
class SoakConfig:
    """Settings of one soak run (s, Hz, px)."""

    minutes: float = 60.0
    cameras: int = 4
    node_fps: float = 10.0
    rtsp_size: tuple[int, int] = (320, 240)
    rtsp_fps: int = 5
    pose_imgsz: tuple[int, int] = (320, 256)
    warmup: float = 0.2           # share of each process's lifetime before RSS is judged
    rss_tolerance: float = 0.10   # peak after warm-up within this share of the level just after it
    max_recovery_s: float = 30.0
    stall_s: float = 12.0         # > the RTSP source's read timeout (5 s) plus FFmpeg's delay (~3 s)
    broker_down_s: float | None = None  # default: 1 % of the run, 2..10 s
    sample_s: float | None = None       # RSS sampling period; default: run / 120, 1..10 s
    cycle_minutes: float = 10.0   # one fault cycle per this many minutes

    @property
    def seconds(self) -> float:
        return 60.0 * self.minutes

    def down_s(self) -> float:
        return self.broker_down_s if self.broker_down_s is not None else min(10.0, max(2.0, 0.01 * self.seconds))

    def period_s(self) -> float:
        return self.sample_s if self.sample_s is not None else min(10.0, max(1.0, self.seconds / 120))


@dataclass
class Fault:
    """One scheduled fault: ``at`` s after the nodes' start; ``start``/``end`` wall clock (s) once done."""

    name: str
    at: float
    start: float = float("nan")
    end: float = float("nan")
    detail: dict = field(default_factory=dict)


FAULT_ORDER = ("broker_restart", "camera_stall", "camera_restart", "node_restart", "bad_burst")


def schedule(cfg: SoakConfig) -> list[Fault]:
    """The faults of a run: cycles of :data:`FAULT_ORDER` spread evenly between the warm-up and the last 20 %
    (or 25 s) of the run, which are left for recovery."""
    T = cfg.seconds
    lo, hi = cfg.warmup * T, T - max(0.2 * T, 25.0)
    cycles = max(1, int(cfg.minutes // cfg.cycle_minutes))
    n = cycles * len(FAULT_ORDER)
    step = (hi - lo) / n
    return [Fault(FAULT_ORDER[k % len(FAULT_ORDER)], lo + (k + 0.5) * step) for k in range(n)]


class RowMonitor(threading.Thread):
    """Tails the aggregator's positions.csv: (wall clock s of arrival, row time s, cameras) of each new row."""

    def __init__(self, path: Path, stop: threading.Event) -> None:
        super().__init__(daemon=True)
        self.path, self.stop_event = path, stop
        self.rows: list[tuple[float, float, str]] = []

    def run(self) -> None:
        offset, header, partial = 0, None, ""
        while not self.stop_event.wait(0.2):
            if not self.path.exists():
                continue
            with self.path.open() as fh:
                fh.seek(offset)
                text = fh.read()
                offset = fh.tell()
            now = time.time()
            lines = (partial + text).split("\n")
            partial = lines.pop()
            for row in csv.reader(lines):
                if not row:
                    continue
                if header is None:
                    header = {name: k for k, name in enumerate(row)}
                    continue
                self.rows.append((now, float(row[header["time"]]), row[header["cameras"]]))


class TrackMonitor(threading.Thread):
    """Subscribes to track's per-frame messages: (wall clock s of arrival, capture time s) of each."""

    def __init__(self, url: str, stop: threading.Event) -> None:
        super().__init__(daemon=True)
        from occpos.config import Config
        from occpos.fuse.mqtt import Subscriber

        mq = dataclasses.replace(Config().mqtt, reconnect_min=0.1, reconnect_max=0.5)  # the instrument: fast
        self.sub = Subscriber(f"{url}/{TRACK_TOPIC}", None, mq, name="soak-monitor", session="soak-monitor")
        self.stop_event = stop
        self.frames: list[tuple[float, float]] = []

    def run(self) -> None:
        from occpos.fuse.messages import MessageError, decode_estimates

        while not self.stop_event.is_set():
            for item in self.sub.get_batch(timeout=0.2):
                try:
                    self.frames.append((item.received, decode_estimates(item.payload).time))
                except MessageError:
                    self.frames.append((item.received, float("nan")))
        self.sub.close()


def rss_kb(pid: int) -> int | None:
    """VmRSS of a process (kB), None once it has ended."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except (OSError, ValueError):
        return None
    return None


@dataclass
class Proc:
    """An occpos process of the soak: its role, command, log files, and RSS samples (wall clock s, kB)."""

    name: str
    role: str
    popen: subprocess.Popen
    started: float
    stdout: Path
    stderr: Path
    rss: list[tuple[float, int]] = field(default_factory=list)
    ended: float = float("nan")
    interrupted: bool = False

    @property
    def code(self) -> int | None:
        return self.popen.poll()


def occpos(args: list[str], name: str, role: str, logs: Path) -> Proc:
    """Start ``python -m occpos.cli ARGS`` with this tree's sources first on the path."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT / "src"), os.environ.get("PYTHONPATH", "")]))
    out, err = logs / f"{name}.out", logs / f"{name}.err"
    with out.open("wb") as fo, err.open("wb") as fe:
        p = subprocess.Popen([sys.executable, "-m", "occpos.cli", *args], stdout=fo, stderr=fe, env=env,
                             cwd=str(ROOT))
    return Proc(name, role, p, time.time(), out, err)


def open_session(url: str) -> None:
    """Subscribe once as the aggregator's persistent session (``--session soak``) and leave: the broker keeps
    for it every QoS 1 message the nodes publish before the aggregator itself has started (slow on a loaded
    machine), as it would for an aggregator restarting."""
    from occpos.config import Config
    from occpos.fuse.mqtt import Subscriber

    sub = Subscriber(url, "occpos/+/people", Config().mqtt, session="soak")
    try:
        if not sub.wait_connected(10.0):
            raise RuntimeError(f"cannot connect to the soak's broker {url}")
        time.sleep(0.5)  # the subscription is sent on connection: let the broker acknowledge it
    finally:
        sub.close()


def bad_payloads(now: float, repeat: int) -> dict[str, list[tuple[str, bytes]]]:
    """The burst: per kind the aggregator must count it as, (camera whose topic carries it, payload)."""
    from occpos.fuse.messages import encode_estimates

    def valid(camera: str, frame: int, t: float) -> bytes:
        return encode_estimates(camera, frame, t, [], sent=now)

    kinds: dict[str, list[tuple[str, bytes]]] = {"bad_time": [], "identity": [], "malformed": [], "oversized": []}
    for k in range(repeat):
        f = 10_000_000 + k
        kinds["bad_time"] += [("c1", valid("c1", f, 1e12)), ("c1", valid("c1", f + 1, 1e308)),
                              ("c2", valid("c2", f, now - 1e6)), ("c2", valid("c2", f + 1, now + 100.0))]
        kinds["identity"] += [("c1", valid("c2", f, now)), ("c1", valid("intruder", f, now))]
        kinds["malformed"] += [("c1", b"{not json"), ("c2", b"\xff\xfe\x00"), ("c1", b"[]"),
                               ("c2", b'{"format": "occpos-estimates/1", "camera": "c2"}')]
    kinds["oversized"] = [("c1", b" " * 1_200_000)] * max(1, repeat // 10)
    return kinds


def send_burst(url: str, repeat: int) -> dict:
    """Publish :func:`bad_payloads` (QoS 1) on the nodes' topics; per kind how many; acknowledged in all."""
    from occpos.config import Config
    from occpos.fuse.mqtt import EstimatePublisher

    kinds = bad_payloads(time.time(), repeat)
    pubs = {c: EstimatePublisher(url, c, Config().mqtt, include_keypoints=False, wait_connected=10.0)
            for c in ("c1", "c2")}
    for items in kinds.values():
        for cam, payload in items:
            pubs[cam].publish_payload(payload)
    for p in pubs.values():
        p.close()
    return {"sent": {k: len(v) for k, v in kinds.items()}, "acknowledged": sum(p.delivered for p in pubs.values()),
            "total": sum(len(v) for v in kinds.values())}


def node_counts(proc: Proc) -> dict:
    """The counters a node printed (``published N messages ...: D delivered, U undelivered, X dropped``)."""
    text = proc.stdout.read_text() if proc.stdout.exists() else ""
    line = next((ln for ln in text.splitlines() if ln.startswith("published ")), "")
    if not line:
        return {"sent": 0, "delivered": 0, "undelivered": 0, "dropped": 0}
    tail = line.split(": ", 1)[1].split(", ")
    return {"sent": int(line.split()[1]), **{t.split()[1]: int(t.split()[0]) for t in tail}}


class Soak:
    """One soak run in ``workdir``: :meth:`run` starts everything, injects the faults, stops, and reports."""

    def __init__(self, cfg: SoakConfig, workdir: Path) -> None:
        self.cfg, self.dir = cfg, Path(workdir)
        self.logs = self.dir / "logs"
        self.logs.mkdir(parents=True, exist_ok=True)
        self.procs: list[Proc] = []
        self.faults = schedule(cfg)
        self.stop = threading.Event()
        self.burst: dict = {}
        self.t0 = float("nan")  # wall clock of the nodes' first frame
        self.errors: list[str] = []
        self.subscribed_s = float("nan")  # s from launch to the aggregator's subscription

    # ------------------------------------------------------------------ set-up
    def setup(self) -> None:
        from occpos.camera.model import Camera
        from testkit import look_at_camera

        c = self.cfg
        scene = crossing_scene(c.cameras, duration=LOOP_S, fps=c.node_fps)  # looped by the nodes
        self.cams, self.kps, _ = write_scene(scene, self.dir / "scene")
        (self.dir / "broker").mkdir(exist_ok=True)
        self.broker = Broker(self.dir / "broker", auth=False, persistent=True)
        self.broker.start()
        self.rtsp = RtspServer(width=c.rtsp_size[0], height=c.rtsp_size[1], fps=c.rtsp_fps,
                               log_path=self.logs / "rtsp.log").start()
        w, h = c.rtsp_size
        K = [[0.8 * w, 0.0, (w - 1) / 2], [0.0, 0.8 * w, (h - 1) / 2], [0.0, 0.0, 1.0]]
        cam: Camera = look_at_camera([0.0, -6.0, 3.0], [0.0, 0.0, 0.0], K=K, size=(w, h), name="rtsp")
        self.rtsp_cam = self.dir / "rtsp.yaml"
        cam.save(self.rtsp_cam)
        self.track_cfg = self.dir / "track.yaml"
        self.track_cfg.write_text(f"pose:\n  imgsz: [{c.pose_imgsz[0]}, {c.pose_imgsz[1]}]\n  intra_op_threads: 1\n")

    def start_node(self, k: int, until: float, start_at: float | None) -> Proc:
        """Node of camera ``k`` publishing until wall clock ``until`` (looped file, live clock)."""
        name = f"c{k + 1}"
        n = sum(p.role == "node" and p.name.startswith(name) for p in self.procs)
        begin = start_at if start_at is not None else time.time()
        args = ["publish", "--camera", str(self.cams[k]), "--keypoints", str(self.kps[k]), "--broker",
                self.broker.url, "--loop", "0", "--duration", f"{max(0.1, until - begin):.3f}", "--no-keypoints"]
        if start_at is not None:
            args += ["--start-at", f"{start_at:.3f}", "--catch-up"]
        proc = occpos(args, f"{name}-{n}", "node", self.logs)
        self.procs.append(proc)
        return proc

    def start_services(self) -> None:
        """The aggregator and track (both run until :meth:`wait_all` stops them)."""
        agg_dir = self.dir / "aggregate"
        cams = ",".join(f"c{k + 1}" for k in range(self.cfg.cameras))
        self.procs.append(occpos(["aggregate", "--broker", self.broker.url, "--topic", "occpos/+/people", "-o",
                                  str(agg_dir), "--session", "soak", "--fps", f"{self.cfg.node_fps:g}",
                                  "--cameras", cams, "--quiet"],
                                 "aggregate", "aggregate", self.logs))
        self.procs.append(occpos(["track", self.rtsp.url, "--camera", str(self.rtsp_cam), "-o",
                                  str(self.dir / "track"), "--publish", f"{self.broker.url}/{TRACK_TOPIC}",
                                  "--config", str(self.track_cfg), "--no-video", "--no-map", "--quiet"],
                                 "track", "track", self.logs))

    def wait_subscribed(self) -> None:
        """Until the aggregator has subscribed (its fused.jsonl exists; at most 30 s after t0)."""
        agg = next(p for p in self.procs if p.role == "aggregate")
        while not (self.dir / "aggregate" / "fused.jsonl").exists():
            if agg.code is not None or time.time() > self.t0 + 30:
                raise RuntimeError(f"the aggregator did not subscribe: {agg.stderr.read_text()[-2000:]}")
            time.sleep(0.1)
        self.subscribed_s = time.time() - (self.t0 - STARTUP_S)  # later than t0: the broker kept the messages

    # ------------------------------------------------------------------ faults
    def node_until(self, after: float) -> float:
        """Wall clock at which the last camera's current node stops: the next node restart after ``after`` s, or
        the end of the run."""
        nxt = [f.at for f in self.faults if f.name == "node_restart" and f.at > after + 1e-6]
        return self.t0 + (nxt[0] if nxt else self.cfg.seconds)

    def inject(self) -> None:
        """Run the scheduled faults one after the other (a thread); failures are recorded, never raised."""
        for f in self.faults:
            if self.stop.wait(max(0.0, self.t0 + f.at - time.time())):
                return
            f.start = time.time()
            try:
                getattr(self, f"_{f.name}")(f)
            except Exception as exc:  # noqa: BLE001 - a fault that could not be injected is a reported failure
                self.errors.append(f"{f.name} at {f.at:.0f} s: {exc!r}")
            f.end = time.time()

    def _broker_restart(self, f: Fault) -> None:
        f.detail["down_s"] = self.cfg.down_s()
        self.broker.restart(down_s=self.cfg.down_s())

    def _camera_stall(self, f: Fault) -> None:
        assert self.rtsp.proc is not None
        f.detail["stall_s"] = self.cfg.stall_s
        os.kill(self.rtsp.proc.pid, signal.SIGSTOP)  # frozen: its TCP connection stays open, no data
        time.sleep(self.cfg.stall_s)
        os.kill(self.rtsp.proc.pid, signal.SIGCONT)

    def _camera_restart(self, f: Fault) -> None:
        self.rtsp.stop()
        time.sleep(1.0)
        self.rtsp.start()

    def _node_restart(self, f: Fault) -> None:
        k = self.cfg.cameras - 1
        old = [p for p in self.procs if p.role == "node" and p.name.startswith(f"c{k + 1}-")][-1]
        old.popen.wait(30)  # it ends by its --duration now (and flushes)
        # the new node's first frame: the next start of the looped file after NODE_STARTUP_S, so that it sees
        # the people where the other cameras see them (a real camera restarts in the same scene)
        n = -(-(time.time() + NODE_STARTUP_S - self.t0) // LOOP_S)
        start_at = self.t0 + n * LOOP_S
        f.detail.update(old_exit=old.code, publishing_gap_s=round(start_at - f.start, 2))
        self.start_node(k, self.node_until(f.at), start_at)
        time.sleep(max(0.0, start_at - time.time()))  # the fault ends when the new node's first frame is due

    def _bad_burst(self, f: Fault) -> None:
        r = send_burst(self.broker.url, repeat=25)
        f.detail.update(r)
        for kind, n in r["sent"].items():
            self.burst[kind] = self.burst.get(kind, 0) + n
        self.burst["unacknowledged"] = self.burst.get("unacknowledged", 0) + r["total"] - r["acknowledged"]

    # ------------------------------------------------------------------ run
    def sample(self) -> None:
        now = time.time()
        for p in self.procs:
            if p.ended == p.ended:  # not NaN: already ended
                continue
            kb = rss_kb(p.popen.pid) if p.code is None else None
            if kb is None:
                p.ended = now
            else:
                p.rss.append((now, kb))

    def run(self) -> dict:
        """Everything, start to end; returns the report (:func:`report`)."""
        T, period = self.cfg.seconds, self.cfg.period_s()
        self.setup()
        # every process is launched now and the nodes' first frame is due at t0: their capture times are the
        # wall clock only when they are ready by then (a node started after --start-at stamps times behind it)
        self.t0 = time.time() + STARTUP_S
        open_session(self.broker.url)
        self.start_services()
        for k in range(self.cfg.cameras):
            until = self.node_until(-1.0) if k == self.cfg.cameras - 1 else self.t0 + T
            self.start_node(k, until, self.t0)
        rows, track = RowMonitor(self.dir / "aggregate" / "positions.csv", self.stop), None
        try:
            self.wait_subscribed()
            track = TrackMonitor(self.broker.url, self.stop)
            rows.start()
            track.start()
            faults = threading.Thread(target=self.inject, daemon=True)
            faults.start()
            self.wait_all(period)
        finally:
            self.stop.set()
            self.teardown()
        return report(self, rows.rows, track.frames if track else [])

    def wait_all(self, period: float) -> None:
        """Sample RSS until the nodes have ended (their --duration), then stop the aggregator and track with SIGINT
        (after ``DRAIN_S`` s for the last messages) and wait for them."""
        services = [p for p in self.procs if p.role in ("aggregate", "track")]
        stop_at = None
        while True:
            self.sample()
            nodes_done = all(p.code is not None for p in self.procs if p.role == "node")
            if stop_at is None and nodes_done and time.time() > self.t0 + self.cfg.seconds:
                stop_at = time.time() + DRAIN_S
            if stop_at is not None and time.time() >= stop_at:
                for p in services:
                    if p.code is None and p.popen.returncode is None and not p.interrupted:
                        p.popen.send_signal(signal.SIGINT)
                        p.interrupted = True
                if all(p.code is not None for p in services):
                    break
                if time.time() - stop_at > 60:
                    self.errors.append("aggregate/track did not stop within 60 s of SIGINT: killed")
                    for p in services:
                        if p.code is None:
                            p.popen.kill()
            time.sleep(0.2 if stop_at is not None else period)

    def teardown(self) -> None:
        for p in self.procs:
            if p.code is None:
                self.errors.append(f"{p.name} still running at the end: killed")
                p.popen.kill()
                p.popen.wait(10)
        for obj in (getattr(self, "rtsp", None), getattr(self, "broker", None)):
            if obj is None:
                continue
            stop = obj.stop
            try:
                stop()
            except Exception as exc:  # noqa: BLE001
                self.errors.append(f"teardown: {exc!r}")


# ---------------------------------------------------------------------- report
def rss_verdict(p: Proc, warm_end: float, tolerance: float) -> dict:
    """RSS of one process: its warm-up ends at wall clock ``warm_end`` or :data:`MIN_WARMUP_S` after its start,
    whichever is later; level = median of the first tenth of the later samples, growth = peak after the warm-up
    / level - 1 (judged when at least 3 samples follow the warm-up)."""
    out: dict = {"pid": p.popen.pid, "role": p.role, "samples": len(p.rss),
                 "series_mb": [[round(t - p.started, 1), round(kb / 1024, 1)] for t, kb in p.rss]}
    post = [kb for t, kb in p.rss if t >= max(warm_end, p.started + MIN_WARMUP_S)]
    if len(post) < 3:
        return {**out, "judged": False}
    head = sorted(post[:max(1, len(post) // 10)])
    level = head[len(head) // 2]
    growth = max(post) / level - 1.0
    return {**out, "judged": True, "level_mb": round(level / 1024, 1), "peak_mb": round(max(post) / 1024, 1),
            "growth": round(growth, 4), "pass": growth <= tolerance}


def gaps(times: list[float], t0: float, over: float = 1.0) -> list[list[float]]:
    """[start s after t0, length s] of every gap longer than ``over`` s between consecutive capture times."""
    ts = sorted(t for t in times if t == t)
    return [[round(a - t0, 1), round(b - a, 2)] for a, b in zip(ts, ts[1:], strict=False) if b - a > over]


def _median(v: list[float]) -> float | None:
    return round(sorted(v)[len(v) // 2], 3) if v else None


def recoveries(f: Fault, rows: list[tuple[float, float, str]], frames: list[tuple[float, float]],
               camera: str) -> dict:
    """Fault end -> first aggregator row captured after it (a row of ``camera`` for a node restart), and ->
    first track message captured after it (s; None = never)."""
    def first(times: list[float]) -> float | None:
        return round(min(times) - f.end, 2) if times else None

    agg = [a for a, t, cams in rows if t > f.end and (f.name != "node_restart" or camera in cams.split(";"))]
    trk = [a for a, t in frames if t > f.end]
    return {"aggregate_s": first(agg), "track_s": first(trk)}


RECOVERY_JUDGED = {"broker_restart": ("aggregate_s", "track_s"), "camera_stall": ("track_s",),
                   "camera_restart": ("track_s",), "node_restart": ("aggregate_s",), "bad_burst": ("aggregate_s",)}


def _summary(path: Path) -> dict:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return {}


def message_accounting(soak: Soak, agg: dict) -> dict:
    """Per camera: acknowledged by its nodes, taken in by the synchroniser, lost (the difference); expired:
    queued by a node longer than ``mqtt.max_backlog_age`` at a reconnection, never sent (sent - delivered -
    undelivered of the node's line), so neither delivered nor lost."""
    sync = agg.get("sync", {})
    out = {}
    for k in range(soak.cfg.cameras):
        cam = f"c{k + 1}"
        counts = [node_counts(p) for p in soak.procs if p.role == "node" and p.name.startswith(cam + "-")]
        delivered = sum(c["delivered"] for c in counts)
        pushed = int(sync.get("pushed", {}).get(cam, 0))
        out[cam] = {"expected": round(soak.cfg.seconds * soak.cfg.node_fps),  # less: a node started late
                    "sent": sum(c["sent"] for c in counts), "delivered": delivered,
                    "undelivered": sum(c["undelivered"] + c["dropped"] for c in counts),
                    "expired": sum(c["sent"] - c["delivered"] - c["undelivered"] for c in counts), "received": pushed,
                    "duplicates": int(sync.get("duplicate", {}).get(cam, 0)),
                    "restarts": int(sync.get("restarts", {}).get(cam, 0)), "lost": delivered - pushed}
    return out


def report(soak: Soak, rows: list[tuple[float, float, str]], frames: list[tuple[float, float]]) -> dict:
    """The JSON report: settings, per-process RSS, messages, bad messages, faults and recovery, exit codes,
    and the criteria (name, value, pass)."""
    cfg = soak.cfg
    agg = _summary(soak.dir / "aggregate" / "summary.json")
    msgs = message_accounting(soak, agg)
    last = f"c{cfg.cameras}"
    n_restarts = sum(f.name == "node_restart" for f in soak.faults)
    crit: list[dict] = []

    def check(name: str, value: object, ok: bool) -> None:
        crit.append({"name": name, "value": value, "pass": bool(ok)})

    rss = {p.name: rss_verdict(p, soak.t0 + cfg.warmup * cfg.seconds, cfg.rss_tolerance) for p in soak.procs}
    for name, v in rss.items():
        if v["judged"]:
            check(f"rss {name} growth after warm-up <= {cfg.rss_tolerance:.0%}", v["growth"], v["pass"])
    check("messages lost (acknowledged by the nodes, not taken in by the aggregator)",
          {c: m["lost"] for c, m in msgs.items()}, all(m["lost"] == 0 for m in msgs.values()))
    check("messages not acknowledged by the broker", {c: m["undelivered"] for c, m in msgs.items()},
          all(m["undelivered"] == 0 for m in msgs.values()))
    # expiry happens at reconnections only: at most what a node produced from the disconnection to the
    # reconnection (the broker's downtime plus the reconnect backoff, mqtt.reconnect_max, plus 5 s of slack)
    from occpos.config import Config

    n_broker = sum(f.name == "broker_restart" for f in soak.faults)
    bound = round(n_broker * cfg.node_fps * (cfg.down_s() + Config().mqtt.reconnect_max + 5.0))
    check(f"messages expired at reconnections (<= {bound}: {n_broker} broker restarts)",
          {c: m["expired"] for c, m in msgs.items()}, all(0 <= m["expired"] <= bound for m in msgs.values()))
    check(f"node restarts counted ({last}: {n_restarts}, others 0)", {c: m["restarts"] for c, m in msgs.items()},
          all(m["restarts"] == (n_restarts if c == last else 0) for c, m in msgs.items()))
    dropped = agg.get("dropped", {})
    bad = {k: v for k, v in soak.burst.items() if k != "unacknowledged"}
    check("bad messages counted per kind (sent == dropped)", {"sent": bad, "dropped": dropped},
          soak.burst.get("unacknowledged", 0) == 0 and all(dropped.get(k, -1) == v for k, v in bad.items()))
    faults = []
    for k, f in enumerate(soak.faults):
        rec = recoveries(f, rows, frames, last)
        # the standing lag after the fault: rows seen from its end to the next fault (median capture -> seen)
        nxt = soak.faults[k + 1].start if k + 1 < len(soak.faults) else float("inf")
        lag = _median([a - t for a, t, _ in rows if f.end <= a < nxt])
        faults.append({"name": f.name, "at_s": round(f.at, 1), "duration_s": round(f.end - f.start, 2),
                       **f.detail, **rec, "row_lag_s": lag})
        for key in RECOVERY_JUDGED[f.name]:
            check(f"{f.name} at {f.at:.0f} s: recovery {key[:-2]} <= {cfg.max_recovery_s:g} s", rec[key],
                  rec[key] is not None and rec[key] <= cfg.max_recovery_s)
    track_sum = _summary(soak.dir / "track" / "summary.json")
    reconnects = track_sum.get("frames", {}).get("source_stats", {}).get("reconnects")
    n_cam = sum(f.name in ("camera_stall", "camera_restart") for f in soak.faults)
    check(f"track's source reconnected after each camera fault ({n_cam})", reconnects,
          reconnects is not None and reconnects >= n_cam)
    codes = {p.name: p.code for p in soak.procs}
    check("exit codes (nodes 0; aggregate and track 130 after SIGINT)", codes,
          all(p.code == EXPECTED_CODES[p.role] for p in soak.procs))
    check("orchestration errors", soak.errors, not soak.errors)
    return {"settings": {**dataclasses.asdict(cfg), "seconds": cfg.seconds, "broker_down_s": cfg.down_s()},
            "workdir": str(soak.dir), "aggregator_subscribed_after_s": round(soak.subscribed_s, 2),
            "rss": rss, "messages": msgs, "bad_messages": soak.burst,
            "aggregate": {k: agg.get(k) for k in ("received", "rows", "fused_frames", "dropped", "reconnects",
                                                  "queue_overflow")},
            "sync": agg.get("sync", {}), "track": track_sum,
            "track_messages_seen": len(frames), "faults": faults,
            # capture -> seen here (s, median): a row's time is its window's mean capture time
            "latency_s": {"aggregate_rows": _median([a - t for a, t, _ in rows]),
                          "track_messages": _median([a - t for a, t in frames])},
            "gaps_s": {"aggregate_rows": gaps(sorted({t for _, t, _ in rows}), soak.t0),
                       "track_messages": gaps([t for _, t in frames], soak.t0)}, "exit_codes": codes, "criteria": crit,
            "pass": all(c["pass"] for c in crit)}


def run_soak(cfg: SoakConfig, workdir: Path | None = None) -> dict:
    """One soak run (in ``workdir``, default a new temporary folder); the report (also ``workdir/report.json``)."""
    reason = rtsp_unavailable()
    if reason is not None:
        raise RuntimeError(f"the RTSP test server cannot run: {reason}")
    folder = Path(workdir) if workdir else Path(tempfile.mkdtemp(prefix="occpos-soak-"))
    r = Soak(cfg, folder).run()
    (folder / "report.json").write_text(json.dumps(r, indent=1, default=str) + "\n")
    return r


def print_report(r: dict) -> None:
    s = r["settings"]
    print(f"soak: {s['minutes']:g} min, {s['cameras']} nodes at {s['node_fps']:g} Hz, RTSP {s['rtsp_size'][0]}x"
          f"{s['rtsp_size'][1]} at {s['rtsp_fps']} fps; work folder {r['workdir']}")
    for name, v in r["rss"].items():
        if v["judged"]:
            print(f"  RSS {name:12s} {v['level_mb']:7.1f} MB after warm-up, peak {v['peak_mb']:7.1f} MB "
                  f"({v['growth']:+.1%})")
    for cam, m in r["messages"].items():
        print(f"  {cam}: {m['sent']} of {m['expected']} frames published, {m['delivered']} acknowledged, "
              f"{m['received']} received, lost {m['lost']}, expired {m['expired']}, duplicates {m['duplicates']}, "
              f"restarts {m['restarts']}")
    print(f"  bad messages sent {r['bad_messages']}; aggregator dropped {r['aggregate']['dropped']}")
    for f in r["faults"]:
        print(f"  fault {f['name']:15s} at {f['at_s']:7.1f} s ({f['duration_s']:.1f} s): recovery aggregate "
              f"{f['aggregate_s']} s, track {f['track_s']} s; then row lag {f['row_lag_s']} s (median)")
    print(f"  latency capture -> seen (median, s): {r['latency_s']}; gaps over 1 s (start, length): {r['gaps_s']}")
    for c in r["criteria"]:
        print(f"  {'PASS' if c['pass'] else 'FAIL'}  {c['name']}: {json.dumps(c['value'], default=str)[:200]}")
    print("soak: PASS" if r["pass"] else "soak: FAIL")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=60.0, help="run length (min; default 60)")
    ap.add_argument("-o", "--output", type=Path, help="JSON report")
    ap.add_argument("--workdir", type=Path, help="folder for the run's files (default: a new temporary one)")
    ap.add_argument("--rtsp-size", default="320x240", help="RTSP test pattern WxH (px)")
    ap.add_argument("--rtsp-fps", type=int, default=5, help="RTSP frame rate (frames/s)")
    ap.add_argument("--max-recovery", type=float, default=30.0, help="recovery criterion (s)")
    ap.add_argument("--cycle-minutes", type=float, default=10.0, help="one fault cycle per this many minutes")
    args = ap.parse_args(argv)
    if not args.minutes > 0:
        ap.error("--minutes: expected a positive number")
    w, h = (int(v) for v in args.rtsp_size.lower().split("x"))
    cfg = SoakConfig(minutes=args.minutes, rtsp_size=(w, h), rtsp_fps=args.rtsp_fps,
                     max_recovery_s=args.max_recovery, cycle_minutes=args.cycle_minutes)
    r = run_soak(cfg, args.workdir)
    if args.output:
        args.output.write_text(json.dumps(r, indent=1, default=str) + "\n")
    print_report(r)
    return 0 if r["pass"] else 1


if __name__ == "__main__":
    sys.exit(main())
