"""Safety zones running live: the zone consumer of ``occpos track --zones`` and ``occpos aggregate --zones``.

:class:`ZoneLive` is a live consumer (:mod:`occpos.app.live`): every frame's rows become
:class:`~occpos.zones.decision.People`, a :class:`~occpos.zones.state.ZoneMonitor` decides every zone, and
OUTDIR/events.jsonl and OUTDIR/zone_states.csv are written and flushed (the same files and rule as
``occpos zones check``). Each new :class:`~occpos.zones.view.ZoneView` goes to the outputs (MQTT, OPC UA, Modbus).

* **Clocks.** The monitor runs on the frames' own clock (the rows' ``time``, as ``zones check`` replays them), so
  the restart delay and ``max_age`` mean the same live and in a replay. events.jsonl's ``capture_time`` is the
  frame's wall-clock capture time (null where the job does not know it) and ``decision_time`` the wall clock of
  the decision, so ``latency`` is the real age of the data decided on.
* **Live response time.** S = K (T_r + stop_time) + C with T_r = max(response_time, p99 of the measured
  capture-to-decision latency) once ``zones.latency_min_frames`` latencies were measured (``zones.measured_latency``).
* **Fault causes** (the ``reason`` of the fault event starts with the cause's name):
  ``stale`` no frame for more than max_age (a watchdog thread checks every max_age / 2, so a stalled source
  turns the zones to fault without new frames), or every camera covering the zone stale (aggregate);
  ``latency`` the frame decided more than ``zones.latency_budget`` s (0: the zone file's response_time) after its
  capture; ``coverage`` part of the floor within S + warning_margin of the zone is seen by no camera
  (:mod:`occpos.zones.coverage`, from the calibrations); ``backend`` the pose backend (or the job) failed;
  ``stopped`` the job ended (the outputs are left in fault, never in a stale 'clear').
* **Active zone set** (:meth:`ZoneLive.set_active`): zones outside it are still decided and written to the files
  (so a zone switched back on has its true state and interlock at once); the outputs show them 'inactive'.

Thread-safe: one lock (``lock``) guards the monitor and the public state (``last``, ``recent_events``, ``view``);
another thread (the web console) reads them with :meth:`ZoneLive.snapshot`, or under ``with zl.lock:``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import sys
import threading
import time as _time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from occpos.app.live import LatencyRecorder, LiveFrame
from occpos.camera.model import Camera
from occpos.config import Config, ZonesConfig
from occpos.errors import InputError, SourceError
from occpos.track.tracker import TrackOutput
from occpos.zones.coverage import ZoneCoverage, zone_coverage
from occpos.zones.decision import FAULT, People
from occpos.zones.output import ZoneWriter
from occpos.zones.spec import ZoneFile
from occpos.zones.state import FrameResult, ZoneEvent, ZoneMonitor
from occpos.zones.view import INACTIVE, ZoneStatus, ZoneView, initial_view

log = logging.getLogger("occpos.zones")

RECENT_EVENTS = 100      # events kept for the web console
SEPARATION_EVERY = 0.5   # s between two updates of the live S from the latency p99 (a quantile costs ~0.5 ms)


class ZoneOutput(Protocol):
    """A zone output (MQTT, OPC UA, Modbus): gets every new view and the events (events.jsonl objects)."""

    def update(self, view: ZoneView, events: list[dict]) -> None: ...

    def close(self) -> None: ...


def people_of(rows: Sequence[TrackOutput]) -> People:
    """A frame's rows -> :class:`People` (ids, (P, 2) m, (P, 2, 2) m^2, coasting flags)."""
    if not rows:
        return People.empty()
    return People(track_id=np.array([r.track_id for r in rows], dtype=int),
                  xy=np.array([[r.x, r.y] for r in rows], dtype=float),
                  cov=np.array([np.asarray(r.cov, dtype=float) for r in rows]).reshape(-1, 2, 2),
                  predicted=np.array([bool(r.predicted) for r in rows], dtype=bool))


def fresh_cameras(frame: LiveFrame, now: float, max_age: float) -> set[str]:
    """The cameras of ``frame`` that are 'ok' and (where known) delivered within ``max_age`` s (wall clock)."""
    return {c.name for c in frame.cameras
            if c.state == "ok" and (c.last_time is None or now - c.last_time <= max_age)}


class ZoneLive:
    """The live zone consumer (module docstring). ``cameras``: the calibrations for the coverage check (none:
    not checked, logged); ``latency``: the job's capture-to-output recorder (None: this consumer measures its
    own capture-to-decision latencies)."""

    def __init__(self, zf: ZoneFile, outdir: str | Path, cfg: ZonesConfig, *, cameras: Sequence[Camera] = (),
                 latency: LatencyRecorder | None = None, outputs: Sequence[ZoneOutput] = (),
                 clock: Callable[[], float] = _time.time, watchdog: bool = True) -> None:
        self.zone_file, self.cfg, self._clock = zf, cfg, clock
        self.monitor = ZoneMonitor(zf)
        self.names = list(self.monitor.names)
        self.lock = threading.RLock()
        self.last: FrameResult | None = None
        self.recent_events: deque[ZoneEvent] = deque(maxlen=RECENT_EVENTS)
        self.budget = cfg.latency_budget or zf.response_time            # s
        self._own_latency = latency is None
        self.latency = latency if latency is not None else LatencyRecorder()
        self.cameras = list(cameras)
        self.coverage: list[ZoneCoverage] | None = None
        self._reach = 0.0
        self._check_coverage(self._separation(max(zf.response_time, self.budget)))
        for z, why in self._blind_zones().items():
            log.warning("zone %s: fault until the cameras see its surroundings: %s", self.names[z], why)
        self.outputs = list(outputs)
        self._active = list(self.names)
        self._states = [FAULT] * len(self.names)
        self._margins = [(float("nan"), -1)] * len(self.names)
        self._reasons = ["no data yet"] * len(self.names)
        self._frame: int | None = None
        self._fatal: str | None = None
        self._closed = False
        self._last_wall: float | None = None
        self._last_capture: float | None = None
        self._s_updated = -np.inf
        self._seq = 0
        self.view = initial_view(self.names, self.separation_in_use(), clock())
        for out in self.outputs:  # every zone in fault until the first frame
            out.update(self.view, [])
        self.writer = ZoneWriter(outdir)
        self._stop = threading.Event()
        self._watchdog = threading.Thread(target=self._watch, name="occpos-zone-watchdog", daemon=True)
        if watchdog:
            self._watchdog.start()

    # ------------------------------------------------------------------ the frame path
    def update(self, frame: LiveFrame) -> None:
        """Decide every zone for this frame, write the files, hand the new view to the outputs."""
        now = self._clock()
        people = people_of(frame.rows)
        latency = None if frame.capture_time is None else now - frame.capture_time
        with self.lock:
            if self._closed:
                return
            if latency is not None and self._own_latency:
                self.latency.add(latency)
            self._update_separation(now)
            last = self.monitor.last_time
            t = frame.time if last is None else max(frame.time, last)   # never backwards (monitor contract)
            faults = self._faults(frame, latency, now)
            res = self.monitor.step_forced(frame.frame, t, people, faults)
            for z, why in faults.items():  # a zone already in fault gets no event: the outputs say why
                self._reasons[z] = why
            events = [self._stamp(e, frame, now) for e in res.events]
            self._last_wall, self._last_capture, self._frame = now, frame.capture_time, frame.frame
            for z, d in enumerate(res.decisions):
                self._states[z], self._margins[z] = d.state, (d.min_margin, d.track_id)
            self.last = FrameResult(res.decisions, events)
            self._publish(self.last, now)

    def _faults(self, frame: LiveFrame, latency: float | None, now: float) -> dict[int, str]:
        """zone index -> reason, for every zone a live fault cause holds this frame (the first cause wins)."""
        every = range(len(self.names))
        if self._fatal is not None:
            return dict.fromkeys(every, self._fatal)
        if latency is not None and latency > self.budget:
            return dict.fromkeys(every, f"latency: the frame was decided {latency:.3f} s after its capture, "
                                        f"over the budget of {self.budget:.3f} s")
        faults: dict[int, str] = {}
        fresh = fresh_cameras(frame, now, self.zone_file.max_age)
        for z in every:
            covering = set(self.coverage[z].covering) if self.coverage else {c.name for c in frame.cameras}
            if covering and not covering & fresh:
                faults[z] = (f"stale: no camera covering the zone delivered a frame within max_age = "
                             f"{self.zone_file.max_age:g} s ({', '.join(sorted(covering))})")
        for z, why in self._blind_zones().items():
            faults.setdefault(z, why)
        return faults

    def _stamp(self, ev: ZoneEvent, frame: LiveFrame | None, now: float) -> ZoneEvent:
        """The event with wall-clock capture and decision times (the monitor runs on the frame clock)."""
        capture = frame.capture_time if frame is not None and ev.frame == frame.frame else self._last_capture
        reason = f"stale: {ev.reason}" if ev.reason.startswith("no data for more than") else ev.reason
        return dataclasses.replace(ev, capture_time=capture, decision_time=now, reason=reason)

    def _publish(self, result: FrameResult, now: float) -> None:
        """Write, remember and hand out one frame's (or one check's) result; the caller holds the lock."""
        self.writer.write(result)
        for ev in result.events:
            z = self.names.index(ev.zone)
            self._states[z], self._reasons[z] = ev.state, ev.reason
            self.recent_events.append(ev)
            if ev.state == FAULT:  # the job's own end is no alarm
                (log.info if ev.reason.startswith("stopped") else log.warning)("zone %s: fault: %s", ev.zone,
                                                                               ev.reason)
        self._seq += 1
        self.view = self._make_view(now)
        records = [ev.record() for ev in result.events]
        for out in self.outputs:
            out.update(self.view, records)

    def _make_view(self, now: float) -> ZoneView:
        zones = tuple(ZoneStatus(n, self._states[z] if n in self._active else INACTIVE, self._margins[z][0],
                                 self._margins[z][1], self._reasons[z], self._frame)
                      for z, n in enumerate(self.names))
        return ZoneView(self._seq, now, zones, float(np.max(self.monitor.rule.separation)), tuple(self._active))

    def snapshot(self) -> tuple[ZoneView, FrameResult | None, list[ZoneEvent]]:
        """(the latest view, the latest frame's result, the recent events oldest first), read under the lock."""
        with self.lock:
            return self.view, self.last, list(self.recent_events)

    # ------------------------------------------------------------------ separation and coverage
    def _separation(self, response_time: float) -> np.ndarray:
        """(Zn,) S per zone (m, ISO 13855 / ISO/TS 15066) with the response time ``response_time`` s."""
        return self.zone_file.separations_for(response_time)

    def live_response_time(self) -> float:
        """T_r (s): max(response_time, measured latency p99) once enough latencies were measured."""
        rt = self.zone_file.response_time
        if not self.cfg.measured_latency or self.latency.count < self.cfg.latency_min_frames:
            return rt
        p99 = self.latency.quantile_s(0.99)
        return rt if p99 is None else max(rt, p99)

    def separation_in_use(self) -> float:
        """The largest S (m) over the zones decided with now (the live response time's); per zone:
        :meth:`separations_in_use`."""
        with self.lock:
            return float(np.max(self.monitor.rule.separation))

    def separations_in_use(self) -> list[float]:
        """S (m) per zone, in the zone file's order, decided with now."""
        with self.lock:
            return [float(v) for v in np.atleast_1d(self.monitor.rule.separation)]

    def _update_separation(self, now: float) -> None:
        if now - self._s_updated < SEPARATION_EVERY:
            return
        self._s_updated = now
        s = self._separation(self.live_response_time())
        if not np.array_equal(s, self.monitor.rule.separation):
            self.monitor.rule.separation = s
            self._check_coverage(s)

    def _check_coverage(self, separation: np.ndarray) -> None:
        """(Re)sample the bands when S + warning_margin grows past the sampled reach (once at start)."""
        if not self.cameras:
            if self.coverage is None and self._reach == 0.0:
                log.warning("zones: no camera calibrations given: the coverage check is not made")
                self._reach = np.inf
            return
        reach = [float(s) + z.warning_margin for s, z in zip(separation, self.zone_file.zones, strict=True)]
        if self.coverage is not None and max(reach) <= self._reach:
            return
        self._reach = max(reach) * 1.25                                  # head room for a growing S
        self.coverage = zone_coverage(self.zone_file.zones, [self._reach] * len(reach), self.cameras,
                                      self.cfg.coverage_step, self.cfg.coverage_margin_px)

    def _blind_zones(self) -> dict[int, str]:
        """zone index -> 'coverage: ...' for the zones whose band within S + warning_margin has blind samples."""
        if not self.coverage:
            return {}
        s = np.atleast_1d(self.monitor.rule.separation)
        out = {}
        for z, cov in enumerate(self.coverage):
            reach = float(s[z]) + self.zone_file.zones[z].warning_margin
            share, where = cov.blind(reach)
            if share > 0 and where is not None:
                out[z] = (f"coverage: {100 * share:.1f} % of the floor within S + warning_margin = {reach:.2f} m "
                          f"of the zone is seen by no camera (e.g. at x = {where[0]:.2f}, y = {where[1]:.2f} m)")
        return out

    # ------------------------------------------------------------------ watchdog, faults, control
    def _watch(self) -> None:
        while not self._stop.wait(self.zone_file.max_age / 2):
            self.check()

    def check(self) -> None:
        """The watchdog's check: zones whose last frame is older than max_age (wall clock) turn to fault; the
        view's ``seq`` advances either way (the outputs' heartbeat of the zone layer)."""
        now = self._clock()
        with self.lock:
            if self._closed:
                return
            events: list[ZoneEvent] = []
            if self._last_wall is not None and self.monitor.last_time is not None:
                src_now = self.monitor.last_time + (now - self._last_wall)   # the frame clock, advanced
                events = [self._stamp(e, None, now) for e in self.monitor.expire(src_now)]
            self._publish(FrameResult(events=events), now)

    def fault_all(self, reason: str) -> None:
        """Every zone to fault with ``reason`` (the job calls it with 'backend: ...' before it exits with its
        error); later frames stay fault."""
        now = self._clock()
        with self.lock:
            if self._closed:
                return
            self._fatal = reason
            t = self.monitor.last_time if self.monitor.last_time is not None else 0.0
            events = [self._stamp(e, None, now) for e in self.monitor.force_fault(reason, t)]
            self._publish(FrameResult(events=events), now)

    def reset_interlock(self, zone: str) -> bool:
        """Release ``zone``'s restart interlock at the next frame when only the interlock holds it (see
        :meth:`ZoneMonitor.reset_interlock`); InputError for an unknown zone."""
        with self.lock:
            if zone not in self.names:
                raise InputError(f"zone {zone!r}: not in {self.zone_file.path} (zones: {', '.join(self.names)})")
            done = self.monitor.reset_interlock(zone)
        log.info("zone %s: restart interlock reset %s", zone, "requested" if done else "refused (not held by it)")
        return done

    def set_active(self, names: list[str]) -> None:
        """The active zone set (the others show 'inactive' on the outputs); InputError naming an unknown zone."""
        if not isinstance(names, (list, tuple)) or not all(isinstance(n, str) for n in names):
            raise InputError(f"active zones: expected a list of zone names, got {names!r:.80}")
        unknown = [n for n in names if n not in self.names]
        if unknown or len(set(names)) != len(names):
            raise InputError(f"active zones: {', '.join(unknown) or 'a name given twice'}: expected distinct names "
                             f"among {', '.join(self.names)}")
        with self.lock:
            self._active = [n for n in self.names if n in names]
            now = self._clock()
            self._publish(FrameResult(), now)
        log.info("zones: active set now %s", ", ".join(self._active) or "(none)")

    def files(self) -> dict[str, str]:
        """events.jsonl and zone_states.csv (summary.json ``outputs``)."""
        events, states = self.writer.outputs()
        return {"events": str(events), "zone_states": str(states)}

    def close(self) -> None:
        """Every zone to fault ('stopped', or 'backend: ...' when an exception is ending the job), then stop the
        watchdog, close the outputs and the files. Idempotent."""
        exc = sys.exc_info()[1]
        if not self._closed and self._fatal is None:
            self.fault_all(f"backend: the job failed ({type(exc).__name__}: {exc})"
                           if exc is not None and not isinstance(exc, KeyboardInterrupt)
                           else "stopped: the job ended; no more decisions")
        with self.lock:
            if self._closed:
                return
            self._closed = True
        self._stop.set()
        if self._watchdog.is_alive():
            self._watchdog.join(timeout=5)
        with contextlib.ExitStack() as stack:  # every output closed, even when one fails; files last
            stack.callback(self.writer.close)
            for out in self.outputs:
                stack.callback(out.close)


# ---------------------------------------------------------------------------------------------- the job's zones
@dataclass
class ZoneOptions:
    """What ``track`` / ``aggregate`` were asked for: the zone file and the outputs. ``mqtt_url``: the broker of
    the zone MQTT output (None: no MQTT), with its credentials; ``opcua`` ``opc.tcp://HOST:PORT``; ``modbus``
    ``HOST:PORT``."""

    zones: Path
    opcua: str | None = None
    modbus: str | None = None
    mqtt_url: str | None = None
    username: str | None = None
    password: str | None = None
    tls_ca: str | None = None
    tls_cert: str | None = None
    tls_key: str | None = None
    connect_timeout: float = 10.0


def check_zone_options(opts: ZoneOptions, cfg: Config) -> ZoneFile:
    """Read the zone file and check every output option before anything is opened (InputError, exit 3)."""
    from occpos.fuse.mqtt import check_topic, parse_url
    from occpos.zones.serve_thread import parse_hostport, parse_opcua
    from occpos.zones.spec import read_zones

    zf = read_zones(opts.zones)
    if opts.opcua is not None:
        parse_opcua(opts.opcua)
    if opts.modbus is not None:
        parse_hostport(opts.modbus, "--modbus")
    if opts.mqtt_url is not None and cfg.zones.mqtt:
        parse_url(opts.mqtt_url)
        check_topic(cfg.zones.topic_prefix, "zones.topic_prefix", wildcards=False)
    return zf


def _need(module: str, option: str) -> None:
    """SourceError (exit 4) naming ``option`` when the PLC extra's ``module`` is not installed."""
    import importlib.util

    if importlib.util.find_spec(module) is None:
        raise SourceError(f"{option}: needs {module} (pip install 'occpos[plc]')")


def _outputs(opts: ZoneOptions, cfg: Config, names: list[str], stack: contextlib.ExitStack,
             control: list[ZoneLive]) -> list[ZoneOutput]:
    """The outputs asked for, each closed by ``stack`` until the zone consumer owns them."""
    outputs: list[ZoneOutput] = []
    if opts.mqtt_url is not None and cfg.zones.mqtt:
        from occpos.app.zone_mqtt import ZoneMqtt
        from occpos.fuse.mqtt import TlsFiles

        tls = TlsFiles.resolve(cfg.mqtt, opts.tls_ca, opts.tls_cert, opts.tls_key)
        outputs.append(ZoneMqtt(opts.mqtt_url, names, cfg.mqtt, cfg.zones, username=opts.username,
                                password=opts.password, tls=tls, connect_timeout=opts.connect_timeout))
        stack.callback(outputs[-1].close)
    if opts.opcua is not None:
        from occpos.zones.opcua_server import OpcUaZones

        _need("asyncua", "--opcua")

        def on_active(active: list[str]) -> None:
            if not control:
                raise InputError("active zones: the zone layer is not running yet")
            control[0].set_active(active)

        outputs.append(OpcUaZones(opts.opcua, names, cfg.zones, on_active=on_active))
        stack.callback(outputs[-1].close)
    if opts.modbus is not None:
        from occpos.zones.modbus_server import ModbusZones

        _need("pymodbus", "--modbus")
        outputs.append(ModbusZones(opts.modbus, names))
        stack.callback(outputs[-1].close)
    return outputs


def open_zone_live(opts: ZoneOptions, outdir: str | Path, cfg: Config, *, cameras: Sequence[Camera] = (),
                   latency: LatencyRecorder | None = None) -> ZoneLive:
    """The job's zone consumer with its outputs started (a port in use or no broker: SourceError, exit 4, with
    every output started so far closed again); its ``close()`` closes them."""
    zf = check_zone_options(opts, cfg)
    names = [z.name for z in zf.zones]
    control: list[ZoneLive] = []
    with contextlib.ExitStack() as stack:
        outputs = _outputs(opts, cfg, names, stack, control)
        zl = ZoneLive(zf, outdir, cfg.zones, cameras=cameras, latency=latency, outputs=outputs)
        stack.pop_all()  # the consumer owns the outputs now
    control.append(zl)
    log.info("zones: %s (S = %.3f m); outputs: %s", ", ".join(names), zl.separation_in_use(),
             ", ".join(type(o).__name__ for o in outputs) or "files only")
    return zl
