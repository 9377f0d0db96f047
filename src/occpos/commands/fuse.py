"""``occpos fuse`` (offline multi-camera fusion), ``occpos aggregate`` (live, MQTT) and ``occpos publish``
(a keypoints file published as a live edge node would)."""

from __future__ import annotations

from pathlib import Path

import typer

from occpos.commands import number, usage, web_address, zone_options

# every file a fuse / aggregate job writes in its output folder (an earlier run's are kept without --overwrite)
FUSE_OUTPUTS = ("positions.csv", "positions.jsonl", "fused.jsonl", "summary.json", "events.jsonl", "zone_states.csv")


def _check_outdir(output: Path, overwrite: bool) -> None:
    from occpos.atomic import check_output_dir

    check_output_dir(output, FUSE_OUTPUTS, overwrite=overwrite)


_OVERWRITE_HELP = "Replace an earlier run's results in the output folder (checked after every input)."


def _load_cfg(config: Path | None):  # noqa: ANN202 - occpos.config.Config, imported lazily
    from occpos.config import load_config

    return load_config(config)


def _load_body(body: Path | None):  # noqa: ANN202
    from occpos.estimate.body import BodyModel

    return BodyModel.load(body) if body is not None else BodyModel.default()


# the client-certificate options of aggregate and publish
_TLS_CERT = typer.Option(None, "--tls-cert", help="Client certificate (PEM) for a broker that requires one "
                         "(mutual TLS; or mqtt.tls_cert).")
_TLS_KEY = typer.Option(None, "--tls-key", help="Private key (PEM, unencrypted) of --tls-cert (or mqtt.tls_key; "
                        "default: in the certificate's file).")
_CONNECT_TIMEOUT = typer.Option(10.0, "--connect-timeout", min=0.1, help="No connection to the broker within this "
                                "many seconds is an error (exit 4).")


def _usage_checked_topics(topic: str | None, publish: str | None) -> None:
    """A malformed MQTT topic of an option is a usage error (exit 2, one line), found before connecting."""
    from occpos.errors import EXIT_USAGE, InputError, OccposError
    from occpos.fuse.mqtt import check_topic

    try:
        if topic is not None:
            check_topic(topic, "--topic", wildcards=True)
        if publish is not None:
            check_topic(publish, "--publish", wildcards=False)
    except InputError as exc:
        raise OccposError(str(exc), exit_code=EXIT_USAGE) from None


def _path(p: Path | None) -> str | None:
    return str(p) if p else None


def fuse(
    camera: list[Path] = typer.Option(None, "--camera", help="Camera file (one per --keypoints, same order)."),
    keypoints: list[Path] = typer.Option(None, "--keypoints", help="Keypoints JSONL of that camera "
                                         "(pixels, times in s)."),
    track_dir: list[Path] = typer.Option(None, "--track-dir", help="An 'occpos track' output folder "
                                         "(positions.csv in m; camera.yaml if present). Repeatable."),
    output: Path = typer.Option(..., "-o", "--output", help="Output folder (positions.csv/jsonl in m, "
                                "fused.jsonl, summary.json); one holding an earlier run's results is refused "
                                "without --overwrite."),
    overwrite: bool = typer.Option(False, "--overwrite", help=_OVERWRITE_HELP),
    body: Path = typer.Option(None, "--body", help="Body model YAML (ratios, biases in m, weights); "
                              "default: the shipped model."),
    config: Path = typer.Option(None, "--config", help="occpos config YAML (sections fuse, estimate, "
                                "height, track)."),
    fps: float = typer.Option(None, "--fps", callback=number(0, lo_open=True),
                              help="Camera frame rate (Hz); the window is +-1/(2 fps) s. "
                              "Default: fuse.fps, else measured from the frame times."),
    window: float = typer.Option(None, "--window", callback=number(0, lo_open=True),
                                 help="Half-width of the time window (s); overrides --fps."),
    joint: bool = typer.Option(None, "--joint/--no-joint", help="Joint least squares over all cameras' "
                               "keypoints instead of the covariance-weighted mean (default: fuse.joint)."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress display."),
) -> None:
    """Fuse several calibrated cameras offline: align frames by time, cluster, fuse and track (metres)."""
    from occpos.app.fuse_job import run_fuse
    from occpos.camera.model import Camera
    from occpos.estimate.body import BodyModel

    kps = list(keypoints or [])
    if len(camera or []) != len(kps):
        raise usage(f"give one --keypoints per --camera ({len(camera or [])} cameras, {len(kps)} keypoints files)")
    if not kps and not track_dir:
        raise usage("no inputs: give --camera/--keypoints pairs or --track-dir folders")
    cfg = _load_cfg(config)
    if window is not None:
        cfg.fuse.window = window
    if joint is not None:
        cfg.fuse.joint = joint
    cams = [Camera.load(p) for p in (camera or [])]
    bm = BodyModel.load(body) if body is not None else None  # None: each camera's convention default
    _check_outdir(output, overwrite)
    s = run_fuse(cams, kps, list(track_dir or []), output, cfg, body=bm, fps=fps, progress=not quiet)
    sync = s.get("sync", {})
    typer.echo(f"fused {s['messages']} camera frames into {s['fused_frames']} windows "
               f"(+-{(s['window_s'] or 0) * 1000:.1f} ms), {s['rows']} track rows, "
               f"{s['tracks']} tracks; discarded by the sync {100 * sync.get('discarded_fraction', 0):.1f} %; "
               f"wrote {output}/positions.csv")


def aggregate(
    broker: str = typer.Option(..., "--broker", help="Broker URL mqtt://HOST:PORT (mqtts:// for TLS)."),
    topic: str = typer.Option("occpos/+/people", "--topic", help="Topic filter of the nodes' messages."),
    output: Path = typer.Option(..., "-o", "--output", help="Output folder (positions.csv/jsonl in m, "
                                "fused.jsonl, summary.json); one holding an earlier run's results is refused "
                                "without --overwrite."),
    overwrite: bool = typer.Option(False, "--overwrite", help=_OVERWRITE_HELP),
    publish: str = typer.Option(None, "--publish", help="Also publish the fused tracks (JSON, m) on this topic."),
    username: str = typer.Option(None, "--username", help="Broker user name."),
    password: str = typer.Option(None, "--password", help="Broker password (or OCCPOS_MQTT_PASSWORD).",
                                 envvar="OCCPOS_MQTT_PASSWORD"),
    tls_ca: Path = typer.Option(None, "--tls-ca", help="CA certificate file (PEM) for TLS."),
    tls_cert: Path = _TLS_CERT,
    tls_key: Path = _TLS_KEY,
    connect_timeout: float = _CONNECT_TIMEOUT,
    session: str = typer.Option(None, "--session", help="Persistent MQTT session name: with QoS 1 the broker keeps "
                                "what is published while the aggregator is away (and, with broker persistence, "
                                "across a broker restart)."),
    fps: float = typer.Option(None, "--fps", callback=number(0, lo_open=True),
                              help="Camera frame rate (Hz); the window is +-1000/(2 fps) ms. "
                              "Default: fuse.fps, else measured from the first messages."),
    duration: float = typer.Option(None, "--duration", callback=number(0),
                                   help="Stop after this many seconds (default: "
                                   "until Ctrl-C)."),
    cameras: str = typer.Option(None, "--cameras", help="Comma-separated camera ids to wait for before the "
                                "first window (default: whoever publishes within mqtt.camera_timeout s)."),
    camera_file: list[Path] = typer.Option(None, "--camera", help="Camera files (needed for --joint and for "
                                           "fuse.negative_evidence)."),
    body: Path = typer.Option(None, "--body", help="Body model YAML for --joint (ratios; biases in m)."),
    joint: bool = typer.Option(None, "--joint/--no-joint", help="Joint least squares over all cameras' "
                               "keypoints (needs --camera files and keypoints in the messages)."),
    config: Path = typer.Option(None, "--config", help="occpos config YAML (sections fuse, mqtt, track, height)."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress display."),
    zones: Path = typer.Option(None, "--zones", help="Zone file Z.yaml (occpos-zones/1, m, s): decide the zones on "
                               "every fused window, write events.jsonl and zone_states.csv, publish the zone states "
                               "on --broker (zones.mqtt; topics zones.topic_prefix). The --camera files give the "
                               "coverage check."),
    opcua: str = zone_options.OPCUA,
    modbus: str = zone_options.MODBUS,
    web: str = typer.Option(None, "--web", callback=web_address, help="Serve the live console (map, zones, "
                            "health, /api/state, /ws, /metrics) on HOST:PORT while aggregating; HOST defaults to "
                            "127.0.0.1, port 0 = any free port. docs/console.md."),
) -> None:
    """Live aggregator: subscribe to the nodes, synchronise (seed 000 Algorithm 1), fuse, track, write."""
    from occpos.app.aggregator import run_aggregator
    from occpos.camera.model import Camera

    _usage_checked_topics(topic, publish)
    cfg = _load_cfg(config)
    if joint is not None:
        cfg.fuse.joint = joint
    cams = {c.name: c for c in (Camera.load(p) for p in (camera_file or []))}
    bm = _load_body(body) if cfg.fuse.joint else None
    _check_outdir(output, overwrite)
    expected = [c.strip() for c in cameras.split(",") if c.strip()] if cameras else None
    live = _aggregate_zones(zones, opcua, modbus, output, cfg, list(cams.values()), broker=broker,
                            username=username, password=password, tls_ca=_path(tls_ca), tls_cert=_path(tls_cert),
                            tls_key=_path(tls_key), connect_timeout=connect_timeout)
    try:
        if web is not None:  # last of the live consumers: it shows what those before it decided on the same window
            from occpos.app.web.launch import open_console

            zone_live = live[0] if live else None  # _aggregate_zones: the zone consumer or nothing
            live.append(open_console(web, cfg.web, list(cams.values()), zones=zone_live, broker=broker))
        s = run_aggregator(broker, topic, output, cfg, publish=publish, username=username, password=password,
                           tls_ca=_path(tls_ca), tls_cert=_path(tls_cert), tls_key=_path(tls_key), fps=fps,
                           duration=duration, expected=expected, cameras=cams, body=bm, progress=not quiet,
                           connect_timeout=connect_timeout, session=session, live=live)
    finally:
        for c in live:  # also when the aggregator could not start (closing twice is a no-op)
            c.close()
    sync = s.get("sync", {})
    stale = [c for c, v in s["cameras"].items() if v["stale_events"]]
    typer.echo(f"received {s['received']} messages from {len(s['cameras'])} cameras, {s['fused_frames']} "
               f"windows, {s['rows']} track rows; obsolete {sum(sync.get('obsolete', {}).values())}, late "
               f"{sum(sync.get('late', {}).values())}, duplicate {sum(sync.get('duplicate', {}).values())}; dropped "
               + ", ".join(f"{k} {v}" for k, v in s["dropped"].items())
               + (f"; cameras that stopped publishing: {', '.join(stale)}" if stale else ""))


def _aggregate_zones(zones: Path | None, opcua: str | None, modbus: str | None, output: Path, cfg, cameras: list,
                     *, broker: str, **auth) -> list:  # noqa: ANN001 - Config and Camera, imported lazily
    """The aggregator's live zone consumer (``--zones``; its MQTT output on the aggregator's broker), or []."""
    if zones is None:
        if opcua is not None or modbus is not None:
            raise usage("--opcua and --modbus need --zones Z.yaml")
        return []
    from occpos.app.zone_live import ZoneOptions, open_zone_live

    opts = ZoneOptions(zones=zones, opcua=opcua, modbus=modbus, mqtt_url=broker, **auth)
    return [open_zone_live(opts, output, cfg, cameras=cameras)]


def publish(
    camera: Path = typer.Option(..., "--camera", help="Camera file."),
    keypoints: Path = typer.Option(..., "--keypoints", help="Keypoints JSONL of that camera (pixels)."),
    broker: str = typer.Option(..., "--broker", help="mqtt://HOST:PORT[/TOPIC] (default topic "
                               "occpos/<camera>/people)."),
    speed: float = typer.Option(1.0, "--speed", callback=number(0), help="Pacing: 1 = real time from the frame times, "
                                "2 = twice as fast, 0 = as fast as possible."),
    live_clock: bool = typer.Option(True, "--live-clock/--file-clock", help="Add the wall clock at start "
                                    "to the file's times (s), as a live camera would stamp them."),
    clock_offset: float = typer.Option(0.0, "--clock-offset", callback=number(),
                                       help="Added to every capture time (s)."),
    start_at: float = typer.Option(None, "--start-at", callback=number(0),
                                   help="Unix time (s) at which to publish the first frame "
                                   "(several nodes given the same value run in step; with --live-clock it is "
                                   "also the time base)."),
    catch_up: bool = typer.Option(False, "--catch-up", help="Started after --start-at: skip the frames already "
                                  "due and join the other nodes in step (default: publish them late, with capture "
                                  "times behind the wall clock)."),
    username: str = typer.Option(None, "--username", help="Broker user name."),
    password: str = typer.Option(None, "--password", help="Broker password (or OCCPOS_MQTT_PASSWORD).",
                                 envvar="OCCPOS_MQTT_PASSWORD"),
    tls_ca: Path = typer.Option(None, "--tls-ca", help="CA certificate file (PEM) for TLS."),
    tls_cert: Path = _TLS_CERT,
    tls_key: Path = _TLS_KEY,
    connect_timeout: float = _CONNECT_TIMEOUT,
    no_keypoints: bool = typer.Option(False, "--no-keypoints", help="Leave keypoints out of the messages."),
    loop: int = typer.Option(1, "--loop", min=0, help="Publish the file this many times (0 = endlessly, until "
                             "--duration or Ctrl-C); frame numbers and times go on increasing from pass to pass."),
    duration: float = typer.Option(None, "--duration", callback=number(0, lo_open=True),
                                   help="Stop publishing this many seconds after the first frame (after --start-at)."),
    body: Path = typer.Option(None, "--body", help="Body model YAML (default: the shipped model)."),
    config: Path = typer.Option(None, "--config", help="occpos config YAML."),
) -> None:
    """Edge node from a keypoints file: estimate per frame (m) and publish over MQTT (for tests and demos).

    Exit 4 when no connection to the broker is made within --connect-timeout s, or when messages were not delivered (not
    acknowledged by the broker within mqtt.flush_timeout s of the end, or dropped)."""
    import time

    from occpos.app.edge_node import run_node
    from occpos.camera.model import Camera
    from occpos.errors import SourceError

    cfg = _load_cfg(config)
    cam = Camera.load(camera)
    r = run_node(cam, keypoints, broker, cfg, None if body is None else _load_body(body), speed=speed,
                 username=username, password=password, tls_ca=_path(tls_ca), tls_cert=_path(tls_cert),
                 tls_key=_path(tls_key),
                 include_keypoints=not no_keypoints, clock_offset=clock_offset, start_at=start_at,
                 wait_connected=connect_timeout, time_base=(start_at or time.time()) if live_clock else None,
                 passes=loop, duration=duration, catch_up=catch_up)
    typer.echo(f"published {r['sent']} messages ({r['bytes']} bytes) for camera {r['camera']}: "
               f"{r['delivered']} delivered, {r['undelivered']} undelivered, {r['dropped']} dropped, "
               f"{r.get('expired', 0)} expired (older than mqtt.max_backlog_age at a reconnection)")
    lost = r["undelivered"] + r["dropped"]
    if lost:
        raise SourceError(f"broker {broker}: {lost} of {r['sent'] + r['dropped']} messages not delivered")


def register(app: typer.Typer) -> None:
    """Add ``fuse``, ``aggregate`` and ``publish``."""
    app.command("fuse")(fuse)
    app.command("aggregate", help=f"{aggregate.__doc__}\n\n{zone_options.ZONES_NOTE}")(aggregate)
    app.command("publish")(publish)
