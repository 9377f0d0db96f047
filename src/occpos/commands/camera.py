"""``occpos camera convert`` and ``occpos camera show``."""

from __future__ import annotations

from pathlib import Path

import typer

camera_app = typer.Typer(help="Camera files: convert between formats, show parameters.", no_args_is_help=True)


@camera_app.command("convert")
def convert(
    src: Path = typer.Argument(..., help="Input camera file: occpos .yaml, Pose2Sim/anipose .toml, "
                               "OpenCV FileStorage .yml/.xml."),
    dst: Path = typer.Argument(..., help="Output file; format from the extension (.yaml occpos, .toml Pose2Sim, "
                               ".xml OpenCV) unless --format is given."),
    name: str = typer.Option(None, "--name", help="Camera to take from a multi-camera TOML file."),
    fmt: str = typer.Option(None, "--format", help="Output format: occpos, toml or opencv."),
) -> None:
    """Convert a camera file between formats (units: pixels, metres)."""
    from occpos.camera.io import load_camera, save_camera

    cam = load_camera(src, name=name)
    save_camera(cam, dst, fmt=fmt)
    typer.echo(f"wrote {dst} ({cam.name}, {cam.image_size[0]}x{cam.image_size[1]} px)")


@camera_app.command("show")
def show(
    cam_path: Path = typer.Argument(..., metavar="CAM", help="Camera file (any supported format)."),
    name: str = typer.Option(None, "--name", help="Camera to take from a multi-camera TOML file."),
) -> None:
    """Print intrinsics (px), pose (m), camera height above the floor (m) and field of view (deg)."""
    from occpos.camera.io import load_camera

    typer.echo(load_camera(cam_path, name=name).describe())


def register(app: typer.Typer) -> None:
    app.add_typer(camera_app, name="camera")
