"""``occpos evaluate`` (landmark tables, trajectory metrics) and ``occpos simulate`` (synthetic scenes)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer

from occpos.commands import number, usage


def simulate(
    scene: Path = typer.Argument(..., metavar="SCENE.yaml", help="Scene file (schema: occpos.simulate.scene)."),
    outdir: Path = typer.Option(..., "-o", "--output", help="Output folder (created)."),
    seed: int = typer.Option(None, "--seed", callback=number(0),
                             help="Random seed (integer; default: the scene's 'seed', else 0)."),
    frames: int = typer.Option(None, "--frames", callback=number(1),
                               help="Simulate only the first N frames (frames; default: all)."),
) -> None:
    """Simulate a scene: per camera a keypoints JSONL (pixels) and camera file, truth.csv (m), visits.csv."""
    from occpos.app.simulate_job import run_simulate
    from occpos.atomic import check_output_path

    check_output_path(outdir, folder=True)
    run = run_simulate(scene, outdir, seed=seed, frames=frames)
    res, sc = run.result, run.result.scene
    for name, fl in res.frames.items():
        typer.echo(f"wrote {outdir / (name + '.jsonl')} ({len(fl)} frames) and {outdir / (name + '.yaml')}")
    typer.echo(f"summary: scene={sc.name} seed={res.seed} cameras={len(res.cameras)} people={len(sc.people)} "
               f"frames={sc.n_frames} detections={run.detections} truth_rows={len(res.truth)} "
               f"visits={len(res.visits)} time={run.seconds:.2f}s")


def _frame_range(text: str | None) -> tuple[int, int] | None:
    """``--frames A:B`` -> (A, B), inclusive; a malformed value is a usage error."""
    if text is None:
        return None
    parts = text.split(":")
    try:
        if len(parts) != 2:
            raise ValueError
        a, b = int(parts[0]), int(parts[1])
    except ValueError:
        raise usage(f"expected A:B (first and last frame, inclusive), got {text!r}", "--frames") from None
    if b < a or a < 0:
        raise usage(f"expected 0 <= A <= B, got {text!r}", "--frames")
    return a, b


def evaluate(
    positions: Path = typer.Argument(..., metavar="POSITIONS.csv",
                                     help="positions.csv of occpos track/fuse (frame, time, track_id, x, y in m)."),
    landmarks: Path = typer.Option(None, "--landmarks", help="Landmark mode: CSV id,x,y[,z] in metres."),
    visits: Path = typer.Option(None, "--visits", help="CSV landmark,start_frame,end_frame (frames) or "
                                "landmark,start_time,end_time (s); without it still periods are found."),
    truth: Path = typer.Option(None, "--truth", help="Trajectory mode: CSV frame,id,x,y in metres."),
    gate: float = typer.Option(0.5, "--gate", callback=number(0, lo_open=True),
                               help="Matching distance threshold (m)."),
    frames: str = typer.Option(None, "--frames", help="Evaluate frames A:B only (frame indices, inclusive)."),
    outdir: Path = typer.Option(None, "-o", "--output", help="Report folder (JSON, Markdown, PNG); default: "
                                "eval/ in POSITIONS' folder (eval_<stem>/ for a file not named positions.csv), "
                                "so a run's report stays in its output folder."),
    exclude_predicted: bool = typer.Option(False, "--exclude-predicted", help="Ignore rows with predicted=true "
                                           "(coasting tracks); default: they count like any output."),
    still_radius: float = typer.Option(0.25, "--still-radius", callback=number(0, lo_open=True),
                                       help="Automatic still periods: radius (m)."),
    still_min: float = typer.Option(2.0, "--still-min-duration", callback=number(0),
                                    help="Automatic still periods: shortest (s)."),
    assign_max: float = typer.Option(1.0, "--assign-distance", callback=number(0, lo_open=True),
                                     help="Automatic still periods: farthest "
                                     "landmark assignment (m)."),
    zones: Path = typer.Option(None, "--zones", help="With --truth: also compare the zone states of Z.yaml "
                               "(occpos-zones/1) from the truth and from POSITIONS (needs cov_xx, cov_xy, cov_yy): "
                               "protective-onset recall, onset delay, false protective per hour, fault time "
                               "(zones.json). occpos is a monitoring and assistance layer, not a safety-rated "
                               "device (no PL/SIL)."),
) -> None:
    """Accuracy against landmarks (thesis Tables 5.5-5.8) or truth trajectories (MODA, MODP, MOTA, IDF1)."""
    from occpos.atomic import check_output_path
    from occpos.evaluate.io import read_positions_csv

    _check_modes(landmarks, truth, visits)
    zone_file = _zone_file(zones, truth)
    rng = _frame_range(frames)
    outdir = outdir if outdir is not None else default_report_dir(positions)
    check_output_path(outdir, folder=True, what="report folder")
    pos = read_positions_csv(positions)
    meta = {"positions": str(positions)}
    if landmarks is not None:
        _evaluate_landmarks(pos, positions, landmarks, visits, rng, outdir, meta, not exclude_predicted,
                            (still_radius, still_min, assign_max))
        return
    _evaluate_trajectory(pos, truth, gate, rng, outdir, meta, not exclude_predicted)
    if zone_file is not None:
        _evaluate_zones(positions, truth, zone_file, outdir)


def _zone_file(zones: Path | None, truth: Path | None) -> Any:
    """The --zones file read and checked before any evaluation (None without it); --zones needs --truth."""
    if zones is None:
        return None
    if truth is None:
        raise usage("needs --truth", "--zones")
    from occpos.zones.spec import read_zones

    return read_zones(zones)


def _evaluate_zones(positions: Path, truth: Path, zf: Any, outdir: Path) -> None:
    """Zone mode (with --truth): both runs through the zones, per-zone lines and OUTDIR/zones.json."""
    from occpos.evaluate.zones import evaluate_zones, write_zone_report, zone_lines

    res = evaluate_zones(positions, truth, zf, outdir)
    for line in zone_lines(res):
        typer.echo(line)
    typer.echo(f"wrote {write_zone_report(res, outdir)}, {outdir / 'zones_truth'}, {outdir / 'zones_tracked'}")


def default_report_dir(positions: Path) -> Path:
    """The report folder without ``-o``: ``eval/`` beside POSITIONS (``eval_<stem>/`` when the file is not named
    positions.csv, so positions_smoothed.csv's report does not replace positions.csv's)."""
    return positions.with_name("eval" if positions.stem == "positions" else f"eval_{positions.stem}")


def _check_modes(landmarks: Path | None, truth: Path | None, visits: Path | None) -> None:
    """Exactly one of landmark and trajectory mode, --visits only with landmarks (else usage errors)."""
    if (landmarks is None) == (truth is None):
        raise usage("give exactly one of --landmarks (landmark mode) or --truth (trajectory mode)")
    if visits is not None and landmarks is None:
        raise usage("needs --landmarks", "--visits")


def _echo_assignment(assignment: list[dict]) -> None:
    """One line per automatic still period: the landmark it was assigned to, or the nearest one."""
    for a in assignment:
        typer.echo(f"still period: track {a['track_id']} frames {a['start_frame']}-{a['end_frame']} at "
                   f"({a['x']:.3f}, {a['y']:.3f}) m -> "
                   + (f"landmark {a['landmark']} ({a['distance']:.3f} m; next "
                      f"{a['second_distance']:.3f} m)" if a["landmark"] else
                      f"unassigned (nearest {a['nearest']} at {a['distance']:.3f} m)"))


def _landmark_visits(pos: dict, positions: Path, lms: dict, visits: Path | None, meta: dict,
                     include_predicted: bool, still: tuple[float, float, float]) -> tuple[list, list | None]:
    """(visits, automatic assignment or None): from the --visits file, else the still periods (``still`` = radius
    m, shortest s, farthest assignment m) assigned to landmarks; notes the source in ``meta``."""
    from occpos.errors import InputError
    from occpos.evaluate.io import read_visits_csv
    from occpos.evaluate.landmarks import assign_still_periods, still_periods

    if visits is not None:
        vis = read_visits_csv(visits, lms)
        meta["visits_source"] = f"`{visits}`"
        return vis, None
    still_radius, still_min, assign_max = still
    periods = still_periods(pos, still_radius, still_min, include_predicted=include_predicted)
    vis, assignment = assign_still_periods(periods, lms, assign_max)
    meta["visits_source"] = (f"automatic still periods (radius {still_radius:g} m, >= {still_min:g} s, "
                             f"assigned within {assign_max:g} m)")
    _echo_assignment(assignment)
    if not vis:
        raise InputError(f"{positions}: no still period within {assign_max:g} m of a landmark "
                         f"(found {len(periods)} still periods); pass --visits")
    return vis, assignment


def _evaluate_landmarks(pos: dict, positions: Path, landmarks: Path, visits: Path | None,
                        rng: tuple[int, int] | None, outdir: Path, meta: dict, include_predicted: bool,
                        still: tuple[float, float, float]) -> None:
    """Landmark mode: accuracy at the visited landmarks (thesis Tables 5.5-5.8), report and summary."""
    from occpos.evaluate.io import read_landmarks_csv
    from occpos.evaluate.landmarks import evaluate_visits, summary_line, table_text
    from occpos.evaluate.report import write_landmark_report

    lms = read_landmarks_csv(landmarks)
    if rng is not None:
        keep = (pos["frame"] >= rng[0]) & (pos["frame"] <= rng[1])
        pos = {k: v[keep] for k, v in pos.items()}
    vis, assignment = _landmark_visits(pos, positions, lms, visits, meta, include_predicted, still)
    meta["landmarks"] = str(landmarks)
    res = evaluate_visits(pos, lms, vis, include_predicted=include_predicted)
    if assignment is not None:
        res["assignment"] = assignment
    files = write_landmark_report(res, outdir, meta)
    typer.echo(table_text(res))
    typer.echo("wrote " + ", ".join(str(f) for f in files))
    typer.echo(summary_line(res))


def _evaluate_trajectory(pos: dict, truth: Path, gate: float, rng: tuple[int, int] | None, outdir: Path,
                         meta: dict, include_predicted: bool) -> None:
    """Trajectory mode: MODA, MODP, MOTA, IDF1 against the truth CSV, report and summary."""
    from occpos.errors import InputError
    from occpos.evaluate.io import read_truth_csv
    from occpos.evaluate.report import write_trajectory_report
    from occpos.evaluate.trajectory import evaluate_trajectory
    from occpos.evaluate.trajectory import summary_line as traj_summary

    gt = read_truth_csv(truth)
    if len(gt["frame"]) == 0 and rng is None:
        raise InputError(f"{truth}: no truth rows; give --frames A:B to score false positives only")
    meta["truth"] = str(truth)
    res = evaluate_trajectory(pos, gt, gate=gate, frames=rng, include_predicted=include_predicted)
    files = write_trajectory_report(res, outdir, meta)
    typer.echo(f"frames {res['frames'][0]}-{res['frames'][1]}: N_gt={res['N_gt']} N_est={res['N_est']} "
               f"TP={res['TP']} FP={res['FP']} FN={res['FN']} IDSW={res['IDSW']} tracks={res['n_tracks']} "
               f"truth_ids={res['n_truth_ids']}")
    cov = res["coverage95"], res["median_nees"]
    typer.echo("covariance: " + ("n/a (the positions have no cov_xx, cov_xy, cov_yy)" if cov[0] is None else
                                 f"inside the 95 % ellipse {cov[0]:.3f} (ideal 0.95), median NEES {cov[1]:.3f} "
                                 f"(ideal 1.39) over {res['cov_matches']} matches"))
    typer.echo("wrote " + ", ".join(str(f) for f in files))
    typer.echo(traj_summary(res))


def register(app: typer.Typer) -> None:
    """Add ``simulate`` and ``evaluate`` to the app."""
    app.command("simulate")(simulate)
    app.command("evaluate")(evaluate)
