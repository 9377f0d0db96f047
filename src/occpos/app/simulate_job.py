"""The job of ``occpos simulate``: a scene file -> per-camera keypoints JSONL and camera files, truth, visits."""

from __future__ import annotations

import time as _time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from occpos.errors import InputError
from occpos.simulate import SimResult, load_scene, run_scene, write_result
from occpos.simulate.zones_section import ZONES_FILE, ZonesSection


@dataclass
class SimulateRun:
    """What one ``occpos simulate`` run made: the result, its files' folder, detections and the time it took (s)."""

    result: SimResult
    outdir: Path
    detections: int
    seconds: float


def run_simulate(scene: Path, outdir: Path, seed: int | None = None, frames: int | None = None) -> SimulateRun:
    """Simulate ``scene`` (the first ``frames`` frames; seed: the scene's unless given) and write its files."""
    t0 = _time.perf_counter()
    sc = load_scene(scene)
    if frames is not None:
        if frames <= 0:
            raise InputError(f"--frames: expected a positive integer, got {frames}")
        sc.n_frames = min(sc.n_frames, frames)
    zones = _checked_zones(sc.zones)
    res = run_scene(sc, seed=seed)
    write_result(res, outdir)
    if zones is not None:
        _write_zones(zones, Path(outdir))
    n_det = sum(len(fk.people) for fl in res.frames.values() for fk in fl)
    return SimulateRun(res, Path(outdir), n_det, _time.perf_counter() - t0)


def _checked_zones(section: ZonesSection | None) -> dict[str, Any] | None:
    """The scene's zones section checked by the zone layer (exit 3 naming the key) -> the mapping to write, with
    moving-zone pose files as absolute paths (they were relative to the section's file)."""
    if section is None:
        return None
    from occpos.zones.spec import parse_zones

    zf = parse_zones(section.data, section.source)
    data = dict(section.data)
    data["zones"] = [dict(z, moving={"file": str(zone.moving.file.resolve())})
                     if zone.moving is not None and zone.moving.file is not None else z
                     for z, zone in zip(section.data["zones"], zf.zones, strict=True)]
    return data


def _write_zones(data: dict[str, Any], outdir: Path) -> Path:
    """OUTDIR/zones.yaml next to truth.csv (``occpos evaluate --truth truth.csv --zones zones.yaml``)."""
    import yaml

    from occpos.atomic import write_text_atomic

    return write_text_atomic(outdir / ZONES_FILE, yaml.safe_dump(data, sort_keys=False))
