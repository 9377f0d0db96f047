"""``occpos zones check``: replay a positions file through safety zones (protective / warning / clear / fault).

occpos is a monitoring and assistance layer, not a safety-rated device: no PL/SIL; the safety function belongs to
certified devices (safety laser scanners, light curtains, safety PLCs). Use the zone states to warn, slow down or
log, never as the only protective measure.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import typer

if TYPE_CHECKING:
    from occpos.zones.spec import ZoneFile

DISCLAIMER = ("occpos is a monitoring and assistance layer, not a safety-rated device: no PL/SIL; the safety "
              "function belongs to certified devices.")

zones_app = typer.Typer(help="Safety zones in floor metres (ISO 13855 S = K * T + C, plus Z from the position "
                        f"uncertainty). {DISCLAIMER}", no_args_is_help=True)


@zones_app.command("check", help=f"""Replay POSITIONS.csv through the zones of Z.yaml and write OUTDIR/events.jsonl
(one line per state change) and OUTDIR/zone_states.csv (one row per zone per frame).

Per frame and zone: d = distance to the polygon (m, 0 inside), sigma_d = sqrt(u^T Sigma u) along the direction u
to the nearest polygon point, Z = Phi^-1(confidence) sigma_d, S = K (response_time + stop_time) + C (ISO 13855;
with machine_speed the ISO/TS 15066 S_p adds v_r response_time + the stopping distance + Z_r). Protective if
d - Z <= S for any person, warning if <= S + warning_margin, else clear; coasting rows count. Once protective (or
in fault) a zone stays protective until d - Z > S has held restart_delay s; a gap without rows longer than
max_age s is a fault. POSITIONS.csv needs cov_xx, cov_xy, cov_yy (m^2; 0 for exact truth positions). A moving
zone (moving: {{file: pose.csv}}) is placed by the machine pose at each frame time; without one it is fault.

{DISCLAIMER}""")
def check(
    positions: Path = typer.Argument(..., help="positions.csv (occpos track/fuse output, or truth positions in "
                                     "that format with zero covariance)."),
    zones: Path = typer.Option(..., "--zones", help="Zone file Z.yaml (format: occpos-zones/1, metres, seconds)."),
    outdir: Path = typer.Option(..., "-o", "--output", help="Output folder for events.jsonl and zone_states.csv."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace the outputs of an earlier run in OUTDIR."),
) -> None:
    from occpos.atomic import check_output_dir
    from occpos.zones.output import EVENTS, STATES
    from occpos.zones.replay import replay
    from occpos.zones.spec import read_zones

    zf = read_zones(zones)
    check_output_dir(outdir, (EVENTS, STATES), overwrite=overwrite)
    summary = replay(positions, zf, outdir)
    _echo_separation(zf)
    for name, secs in summary.seconds.items():
        parts = ", ".join(f"{state} {s:.2f} s" for state, s in sorted(secs.items()))
        typer.echo(f"zone {name}: {parts or 'one frame only'}")
    typer.echo(f"{summary.frames} frames, {summary.events} events; wrote {outdir / EVENTS}, {outdir / STATES}")
    typer.echo(DISCLAIMER)


@zones_app.command("show", help=f"""Draw the zones of Z.yaml on a floor map in metres (OUT.png): each hazard
polygon, its protective distance (the curve at S around it) and warning distance (at S + warning_margin), and
each camera's floor coverage (footprint; warning-curve points no camera sees are marked). With --image (one per
--camera, in order) also OUT_<camera>.png: the same curves projected onto that camera's frame, with the other
cameras' floor footprints.

A moving zone is drawn placed by its pose file at --time (default: the file's first time). The curves are for
a person of zero uncertainty; the decision moves them out by Z = Phi^-1(confidence) sigma_d per person.

{DISCLAIMER}""")
def show(
    zones: Path = typer.Argument(..., metavar="Z.yaml", help="Zone file (format: occpos-zones/1)."),
    cameras: list[Path] = typer.Option(..., "--camera", help="Camera file (occpos camera YAML); repeat for more."),
    images: list[Path] = typer.Option([], "--image", help="A frame of the camera given at the same position "
                                      "(PNG/JPEG of the camera's image size); repeat."),
    out: Path = typer.Option(..., "-o", "--output", help="Floor map PNG; camera views go beside it."),
    time: float = typer.Option(None, "--time", help="Frame time (s) at which moving zones are placed."),
) -> None:
    from occpos.atomic import check_output_path
    from occpos.camera.model import Camera
    from occpos.viz.floor_map import write_png
    from occpos.viz.zones_view import draw_on_frame, render_zone_map, zone_curves
    from occpos.zones.spec import read_zones

    if len(images) > len(cameras):
        from occpos.commands import usage

        raise usage(f"got {len(images)} images for {len(cameras)} cameras (one --image per --camera, in order)",
                    "--image")
    zf = read_zones(zones)
    cams = [Camera.load(c) for c in cameras]
    check_output_path(out, what="floor map PNG")
    curves = zone_curves(zf, cams, time)
    title = f"{zones.name}: occpos is a monitoring aid, not a safety-rated device (no PL/SIL)"
    written = [write_png(out, render_zone_map(zf, cams, curves, title=title))]
    for cam, image in zip(cams, images, strict=False):
        frame = _read_frame(image, cam)
        view = draw_on_frame(frame, cam, curves, [c for c in cams if c is not cam])
        written.append(write_png(out.with_name(f"{out.stem}_{cam.name}.png"), view))
    _echo_separation(zf)
    for zone, c, s_z in zip(zf.zones, curves, zf.separations, strict=True):
        typer.echo(f"zone {zone.name}: protective distance S = {s_z:.3f} m, warning to {s_z + zone.warning_margin:.3f}"
                   f" m; {100 * c.seen_share:.0f} % of the warning curve seen by a camera"
                   f"{'; ' + c.note if c.note else ''}")
    typer.echo("wrote " + ", ".join(str(w) for w in written))
    typer.echo(DISCLAIMER)


def _read_frame(path: Path, cam: Any) -> Any:
    """An image file of the camera's size -> (H, W, 3) BGR; InputError naming the file otherwise."""
    import cv2

    from occpos.errors import InputError

    img = cv2.imread(str(path), cv2.IMREAD_COLOR) if path.is_file() else None
    if img is None:
        raise InputError(f"{path}: cannot read as an image (PNG or JPEG expected)")
    w, h = cam.image_size
    if img.shape[:2] != (h, w):
        raise InputError(f"{path}: expected {w} x {h} px (the image size of camera {cam.name}), got "
                         f"{img.shape[1]} x {img.shape[0]} px")
    return img


def _echo_separation(zf: ZoneFile) -> None:
    """S = K * T + C (ISO 13855), and per zone S_p (ISO/TS 15066) where machine terms add to it."""
    typer.echo(f"S = K * T + C = {zf.approach_speed:g} m/s * ({zf.response_time:g} + {zf.stop_time:g}) s + "
               f"{zf.intrusion:g} m = {zf.separation:.3f} m; Z = {zf.z_factor:.3f} * sigma_d "
               f"(confidence {zf.confidence:g})")
    for zone, s_p in zip(zf.zones, zf.separations, strict=True):
        s_r, s_s = zf.machine_terms(zone)
        if s_r or s_s or zf.machine_uncertainty:
            typer.echo(f"zone {zone.name}: S_p = S_h + S_r + S_s + C + Z_r = {zf.separation - zf.intrusion:.3f} + "
                       f"{s_r:.3f} + {s_s:.3f} + {zf.intrusion:g} + {zf.machine_uncertainty:g} m = {s_p:.3f} m "
                       "(ISO/TS 15066; Z_d = Z per person)")


def register(app: typer.Typer) -> None:
    """Add ``occpos zones``."""
    app.add_typer(zones_app, name="zones")
