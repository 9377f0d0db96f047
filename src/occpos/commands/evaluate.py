"""``occpos evaluate`` (landmark tables, trajectory metrics) and ``occpos simulate`` (synthetic scenes)."""

from __future__ import annotations

from pathlib import Path

import typer


def simulate(
    scene: Path = typer.Argument(..., metavar="SCENE.yaml", help="Scene file (schema: occpos.simulate.scene)."),
    outdir: Path = typer.Option(..., "-o", "--output", help="Output folder (created)."),
    seed: int = typer.Option(None, "--seed", help="Random seed (integer; default: the scene's 'seed', else 0)."),
    frames: int = typer.Option(None, "--frames", help="Simulate only the first N frames (frames; default: all)."),
) -> None:
    """Simulate a scene: per camera a keypoints JSONL (pixels) and camera file, truth.csv (m), visits.csv."""
    import time as _time

    from occpos.simulate import load_scene, run_scene, write_result

    t0 = _time.perf_counter()
    sc = load_scene(scene)
    if frames is not None:
        if frames <= 0:
            from occpos.errors import InputError

            raise InputError(f"--frames: expected a positive integer, got {frames}")
        sc.n_frames = min(sc.n_frames, frames)
    res = run_scene(sc, seed=seed)
    write_result(res, outdir)
    n_det = sum(len(fk.people) for fl in res.frames.values() for fk in fl)
    dt = _time.perf_counter() - t0
    for name, fl in res.frames.items():
        typer.echo(f"wrote {outdir / (name + '.jsonl')} ({len(fl)} frames) and {outdir / (name + '.yaml')}")
    typer.echo(f"summary: scene={sc.name} seed={res.seed} cameras={len(res.cameras)} people={len(sc.people)} "
               f"frames={sc.n_frames} detections={n_det} truth_rows={len(res.truth)} visits={len(res.visits)} "
               f"time={dt:.2f}s")


def register(app: typer.Typer) -> None:
    """Add ``simulate`` and ``evaluate`` to the app."""
    app.command("simulate")(simulate)
