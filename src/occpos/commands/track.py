"""``occpos track``: the main job (frames or keypoints -> tracked floor positions, summary, video, map)."""

from __future__ import annotations

import sys
from pathlib import Path

import typer

from occpos.commands import number, web_address, zone_options

TRACK_HELP = f"""Track people on the floor (metres) from a video/stream or a keypoints file; outputs flushed per
frame.

Ctrl-C / SIGTERM stops cleanly: every written line is complete and summary.json says "interrupted".

{zone_options.ZONES_NOTE}"""


def _zones_given(zones: Path | None, *outputs: str | None) -> Path | None:
    """``--zones``; the zone outputs without it are a usage error (exit 2)."""
    from occpos.commands import usage

    if zones is None and any(o is not None for o in outputs):
        raise usage("--opcua, --modbus and --zone-broker need --zones Z.yaml")
    return zones


def register(app: typer.Typer) -> None:
    """Add ``track`` to the app."""

    @app.command("track", help=TRACK_HELP)
    def track(
        source: str = typer.Argument(None, help="Frames: video file, image folder/glob, webcam index or "
                                     "rtsp:// / http(s):// URL. With --keypoints only used for --video."),
        camera: Path = typer.Option(..., "--camera", "-c", help="Calibrated camera file (occpos YAML, Pose2Sim "
                                    "TOML or OpenCV XML/YAML; pixels, metres)."),
        outdir: Path = typer.Option(..., "--output", "-o", help="Output folder (created): positions.csv/.jsonl, "
                                    "summary.json, map.png, annotated.avi. A folder holding an earlier run's "
                                    "results is refused without --overwrite."),
        overwrite: bool = typer.Option(False, "--overwrite", help="Replace an earlier run's results in the "
                                       "output folder (checked after every input)."),
        keypoints: Path = typer.Option(None, "--keypoints", "-k", help="Keypoints instead of running the pose model: "
                                       "occpos JSONL (occpos-keypoints/1), an OpenPose JSON folder (BODY_25 / "
                                       "COCO-18) or a COCO results JSON; original pixels; times from --fps."),
        body: Path = typer.Option(None, "--body", help="Body model YAML (ratios of person height, biases in "
                                  "metres, weights); default: the shipped one."),
        config: Path = typer.Option(None, "--config", help="Config YAML (units per parameter: "
                                    "'occpos config show')."),
        video: bool = typer.Option(None, "--video/--no-video", help="Write annotated.avi (MJPG, frames at the "
                                   "source rate in frames/s). Default: output.video."),
        map_: bool = typer.Option(None, "--map/--no-map", help="Write map.png (top-down, 1 m grid). "
                                  "Default: output.map."),
        smooth: bool = typer.Option(None, "--smooth/--no-smooth", help="Also write positions_smoothed.csv "
                                    "(RTS smoother over each track, offline). Default: track.smooth."),
        method: str = typer.Option(None, "--method", help="Position method: wmean | lsq | box | ankles "
                                   "(unitless choice). Default: estimate.method."),
        max_frames: int = typer.Option(None, "--max-frames", callback=number(1),
                                       help="Stop after this many frames (frames)."),
        rescale: bool = typer.Option(False, "--rescale", help="Scale K when the frames' size in pixels differs "
                                     "from the calibration's (same aspect ratio)."),
        publish: str = typer.Option(None, "--publish", help="Publish per-frame estimates to "
                                    "mqtt://HOST:PORT/TOPIC (port number, topic string)."),
        landmarks: Path = typer.Option(None, "--landmarks", help="CSV with x,y columns in metres (and name) to "
                                       "draw on the map."),
        fps: float = typer.Option(None, "--fps", callback=number(0, lo_open=True),
                                  help="Frame rate in frames/s of the source (overrides the "
                                  "file header; times = index / fps)."),
        quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress display (frames/s)."),
        zones: Path = typer.Option(None, "--zones", help="Zone file Z.yaml (occpos-zones/1, m, s): decide the "
                                   "zones live and write events.jsonl and zone_states.csv in the output folder "
                                   "(docs/zones_outputs.md)."),
        opcua: str = zone_options.OPCUA,
        modbus: str = zone_options.MODBUS,
        zone_broker: str = typer.Option(None, "--zone-broker", help="With --zones: publish the zone states, "
                                        "events and a heartbeat to mqtt://HOST:PORT (default: the --publish "
                                        "broker, if any; topics zones.topic_prefix)."),
        web: str = typer.Option(None, "--web", callback=web_address, help="Serve the live console (map, "
                                "zones, health, video, /api/state, /ws, /metrics) on HOST:PORT while the job "
                                "runs; HOST defaults to 127.0.0.1 (0.0.0.0 only when given), port 0 = any "
                                "free port (the URL is printed). docs/console.md."),
        realtime: bool = typer.Option(False, "--realtime", help="Pace the input by its frame times (s): a "
                                      "keypoints file or video replays as live (never faster; late frames are "
                                      "not dropped)."),
    ) -> None:
        """Track people on the floor (metres): the command's help is :data:`TRACK_HELP`."""
        from occpos.app.track_job import TrackJob, run_track

        s = run_track(TrackJob(outdir=outdir, camera=camera, source=source, keypoints=keypoints, body=body,
                               config=config, video=video, map=map_, smooth=smooth, method=method,
                               max_frames=max_frames, rescale=rescale, publish=publish, landmarks=landmarks,
                               fps=fps, progress=not quiet, argv=sys.argv[1:], overwrite=overwrite,
                               zones=_zones_given(zones, opcua, modbus, zone_broker), opcua=opcua, modbus=modbus,
                               zone_broker=zone_broker,
                               web=web, realtime=realtime))
        n = len(s["tracks"])
        typer.echo(f"{s['frames']['processed']} frames, {n} tracks, {s['rows']} rows, {s['fps']} frames/s -> "
                   f"{outdir}/positions.csv", err=True)
