"""``occpos evaluate --truth T.csv --zones Z.yaml``: zone states from the truth against those of the tracked run.

Both runs go through the same :class:`occpos.zones.state.ZoneMonitor` (exactly the ``occpos zones check`` rule) on
one frame grid: every frame index from the first to the last of either file, at the truth's times (frames only in
positions.csv: its times; frames in neither: interpolated from the frame index). The truth has zero covariance;
the tracked positions use theirs, coasting rows included (the rule counts them). A grid frame without rows is a
frame in which nobody is seen, as the live monitor would get it (not the replay's gap-means-fault reading).

Per zone, with ``dt`` the time from a frame to the next (the last frame: the median frame period):

* **protective-onset recall**: truth onsets are the frames where the truth zone turns protective from warning or
  clear (the start-up interlock of the first frame is not an onset). An onset is matched when the tracked zone is
  protective or fault at some frame from the onset to the end of that truth episode; recall = matched / onsets.
* **onset delay** (s): from the truth onset to the first such tracked frame (0 when already protective); mean and
  max over the matched onsets. Target: <= response_time + one frame period.
* **false protective**: time (s) the tracked zone is protective or fault while the truth zone is clear or
  warning, outside the ``restart_delay`` tail after each truth protective episode (where the tracked interlock,
  started a little later, still runs); per hour of the evaluated time. **False trips**: tracked protective/fault
  episodes (not the start-up one) that overlap no truth protective/fault frame; per hour. (A tracked episode that
  starts inside a tail without truth cause is a false trip; its time inside the tail is not false time.)
* **time in fault** (s) of the tracked zone (and of the truth zone, e.g. a moving zone without a machine pose).

occpos is a monitoring and assistance layer, not a safety-rated device: no PL/SIL.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from occpos.csvio import read_truth
from occpos.errors import InputError
from occpos.zones.decision import FAULT, PROTECTIVE, People
from occpos.zones.output import ZoneWriter
from occpos.zones.replay import frames as position_frames
from occpos.zones.spec import ZoneFile
from occpos.zones.state import ZoneMonitor

REPORT = "zones.json"


@dataclass(frozen=True)
class Grid:
    """The frame grid of both runs: ``frames`` (F,) consecutive indices, ``times`` (F,) s, ``dt`` (F,) s."""

    frames: np.ndarray
    times: np.ndarray
    dt: np.ndarray


def make_grid(known: dict[int, float]) -> Grid:
    """frame -> time s of the frames in either file -> the :class:`Grid` (missing frames interpolated)."""
    kf = np.array(sorted(known), dtype=np.int64)
    kt = np.array([known[f] for f in kf], dtype=float)
    if np.any(np.diff(kt) < 0):
        bad = int(kf[1:][np.diff(kt) < 0][0])
        raise InputError(f"frame {bad}: time goes backwards between the truth and positions files")
    frames = np.arange(kf[0], kf[-1] + 1)
    times = np.interp(frames, kf, kt)
    steps = np.diff(times)
    period = float(np.median(steps)) if steps.size else 0.0
    return Grid(frames, times, np.append(steps, period))


def truth_people(path: Path) -> tuple[dict[int, People], dict[int, float]]:
    """truth.csv (frame, id, x, y, time) -> people per frame (zero covariance) and frame -> time s."""
    t = read_truth(path)
    if t.rows and "time" not in t.rows[0]:
        raise InputError(f"{path}: needs a time column (s): the zone states depend on time (restart_delay)")
    by_frame: dict[int, list[dict[str, Any]]] = {}
    for r in t.rows:
        by_frame.setdefault(int(r["frame"]), []).append(r)
    ids = {v: k for k, v in enumerate(sorted({str(r["id"]) for r in t.rows}))}
    people, times = {}, {}
    for f, rows in by_frame.items():
        n = len(rows)
        people[f] = People(np.array([ids[str(r["id"])] for r in rows]), np.array([[r["x"], r["y"]] for r in rows]),
                           np.zeros((n, 2, 2)), np.zeros(n, bool))
        times[f] = float(rows[0]["time"])
    return people, times


def run_states(zf: ZoneFile, grid: Grid, people: dict[int, People], outdir: Path | None) -> np.ndarray:
    """Every grid frame through a fresh :class:`ZoneMonitor` -> states (F, Zn) str; writes OUTDIR/events.jsonl
    and zone_states.csv when ``outdir`` is given."""
    monitor = ZoneMonitor(zf)
    states = np.empty((len(grid.frames), len(zf.zones)), dtype=object)
    writer = ZoneWriter(outdir) if outdir is not None else None
    try:
        for k, (f, t) in enumerate(zip(grid.frames.tolist(), grid.times.tolist(), strict=True)):
            res = monitor.step(f, t, people.get(f, People.empty()))
            states[k] = [d.state for d in res.decisions]
            if writer is not None:
                writer.write(res)
    finally:
        if writer is not None:
            writer.close()
    return states


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(F,) bool -> [(first, last)] index runs where it is true."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1).tolist(), (np.flatnonzero(edges == -1) - 1).tolist(), strict=True))


def _onsets(truth: np.ndarray, stop: np.ndarray, times: np.ndarray) -> list[dict[str, Any]]:
    """Truth protective onsets (not the start-up) and their match in the tracked ``stop`` (F,) bool."""
    out = []
    for a, b in _runs(truth == PROTECTIVE):
        if a == 0 or truth[a - 1] == FAULT:
            continue
        hit = np.flatnonzero(stop[a:b + 1])
        out.append({"onset_time": float(times[a]), "end_time": float(times[b]), "matched": bool(hit.size),
                    "delay": float(times[a + hit[0]] - times[a]) if hit.size else None})
    return out


def zone_metrics(truth: np.ndarray, tracked: np.ndarray, grid: Grid, restart_delay: float) -> dict[str, Any]:
    """One zone's (F,) truth and tracked states -> the metrics of the module docstring."""
    times, dt = grid.times, grid.dt
    stop = (tracked == PROTECTIVE) | (tracked == FAULT)
    t_stop = (truth == PROTECTIVE) | (truth == FAULT)
    onsets = _onsets(truth, stop, times)
    tail = np.zeros(len(times), bool)
    for _, b in _runs(t_stop):
        tail |= (times > times[b]) & (times <= times[b] + restart_delay + 1e-9)
    false = stop & ~t_stop & ~tail
    trips = [(a, b) for a, b in _runs(stop) if a > 0 and not t_stop[a:b + 1].any()]
    hours = float(dt.sum()) / 3600.0
    delays = [o["delay"] for o in onsets if o["matched"]]
    n_match = sum(o["matched"] for o in onsets)
    false_s = float(dt[false].sum())
    return {"truth_onsets": len(onsets), "matched_onsets": n_match,
            "recall": n_match / len(onsets) if onsets else None,
            "delay_mean": float(np.mean(delays)) if delays else None,
            "delay_max": float(np.max(delays)) if delays else None,
            "false_protective_s": false_s, "false_protective_s_per_hour": false_s / hours if hours else None,
            "false_trips": len(trips), "false_trips_per_hour": len(trips) / hours if hours else None,
            "fault_s": float(dt[tracked == FAULT].sum()), "truth_fault_s": float(dt[truth == FAULT].sum()),
            "protective_s": float(dt[stop].sum()), "truth_protective_s": float(dt[t_stop].sum()),
            "onsets": onsets}


def evaluate_zones(positions: Path, truth: Path, zf: ZoneFile, outdir: Path | None = None) -> dict[str, Any]:
    """Both runs on one grid and the per-zone metrics; with ``outdir`` also OUTDIR/zones_truth/ and
    OUTDIR/zones_tracked/ (events.jsonl, zone_states.csv of each run)."""
    gt_people, known = truth_people(truth)
    tracked = {}
    for f, t, p in position_frames(positions):
        tracked[f] = p
        known.setdefault(f, t)
    if not known:
        raise InputError(f"{truth}: no truth rows and {positions}: no rows: nothing to evaluate")
    grid = make_grid(known)
    s_truth = run_states(zf, grid, gt_people, None if outdir is None else outdir / "zones_truth")
    s_tracked = run_states(zf, grid, tracked, None if outdir is None else outdir / "zones_tracked")
    period = float(np.median(grid.dt))
    zones = {z.name: zone_metrics(s_truth[:, i], s_tracked[:, i], grid, zf.restart_delay)
             for i, z in enumerate(zf.zones)}
    return {"zones_file": str(zf.path), "frames": [int(grid.frames[0]), int(grid.frames[-1])],
            "duration_s": float(grid.dt.sum()), "frame_period_s": period,
            "delay_target_s": zf.response_time + period, "restart_delay_s": zf.restart_delay, "zones": zones}


def _f(v: float | None, fmt: str = ".3f") -> str:
    return "n/a" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, fmt)


def zone_lines(res: dict[str, Any]) -> list[str]:
    """One console line per zone, then the targets."""
    lines = []
    for name, m in res["zones"].items():
        lines.append(f"zone {name}: protective-onset recall {m['matched_onsets']}/{m['truth_onsets']} = "
                     f"{_f(m['recall'])}, onset delay mean {_f(m['delay_mean'])} s max {_f(m['delay_max'])} s, "
                     f"false protective {m['false_protective_s']:.2f} s ({_f(m['false_protective_s_per_hour'], '.1f')}"
                     f" s/h), false trips {m['false_trips']} ({_f(m['false_trips_per_hour'], '.2f')} /h), "
                     f"fault {m['fault_s']:.2f} s")
    lines.append(f"targets: recall 1.0, onset delay <= response_time + frame period = {res['delay_target_s']:.3f} s, "
                 f"false trips <= 1 per hour (evaluated {res['duration_s'] / 3600:.3f} h)")
    return lines


def write_zone_report(res: dict[str, Any], outdir: Path) -> Path:
    """OUTDIR/zones.json (written whole, atomically)."""
    from occpos.jsonio import write_json

    outdir.mkdir(parents=True, exist_ok=True)
    return write_json(outdir / REPORT, res)
