"""End to end: `occpos fuse` offline on a simulated 3-camera scene; live nodes + aggregator on a real Mosquitto
give the same output; the live system survives a broker restart, a killed node, malformed messages, jitter,
loss and duplicates, a flood of bad timestamps and forged camera names; the edge node's CLI reports brokers it
cannot reach or deliver to (exit 4)."""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from fuse_helpers import crossing_scene, free_port, write_scene
from mqtt_broker import MTLS_BROKER, running
from occpos.cli import main
from occpos.config import Config
from occpos.evaluate.trajectory import evaluate_trajectory
from occpos.track.output import read_positions

FPS = 10.0


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    folder = tmp_path_factory.mktemp("scene")
    cams, kps, truth = write_scene(crossing_scene(3, duration=5.0), folder)
    return folder, cams, kps, truth


@pytest.fixture
def mtls_broker(tmp_path_factory):
    yield from running(tmp_path_factory, **MTLS_BROKER)


def _file_clock(cfg: Config) -> Config:
    """Replays stamped with the file's times (0..5 s) instead of the live clock: no receive-clock check."""
    cfg.fuse.max_clock_skew = cfg.fuse.max_message_age = 0.0
    return cfg


def _fast_replay(cfg: Config) -> Config:
    """Nodes replaying at 2-4x real time with a live clock stamp times up to ~4 s ahead of the wall clock."""
    cfg.fuse.max_clock_skew = 10.0
    return cfg


def _fast_replay_file(tmp_path: Path) -> Path:
    path = tmp_path / "fast-replay.yaml"
    path.write_text("fuse:\n  max_clock_skew: 10.0\n")
    return path


def _metrics(rows, truth):
    rows = [{**r, "frame": int(round(r["time"] * FPS))} for r in rows]
    return evaluate_trajectory(rows, truth, gate=0.5)


def _fuse_cli(cams, kps, out, *extra):
    args = ["fuse"]
    for c, k in zip(cams, kps, strict=True):
        args += ["--camera", str(c), "--keypoints", str(k)]
    return main(args + ["-o", str(out), "--quiet", *extra])


def test_offline_fuse_cli(scene, tmp_path):
    folder, cams, kps, truth = scene
    assert _fuse_cli(cams, kps, tmp_path / "fused") == 0
    rows = read_positions(tmp_path / "fused" / "positions.csv")
    header = (tmp_path / "fused" / "positions.csv").read_text().splitlines()[0].split(",")
    assert header[:3] == ["frame", "time", "track_id"] and header[-1] == "cameras"
    assert any(";" in r["cameras"] for r in rows), "some rows fused from several cameras"
    fused = _metrics(rows, truth)
    assert fused["recall"] > 0.9 and fused["mean_error"] < 0.15
    # the best single camera through the same command
    singles = []
    for c, k in zip(cams, kps, strict=True):
        out = tmp_path / c.stem
        assert _fuse_cli([c], [k], out) == 0
        singles.append(_metrics(read_positions(out / "positions.csv"), truth))
    best = min(s["mean_error"] for s in singles)
    assert fused["mean_error"] < best
    summary = json.loads((tmp_path / "fused" / "summary.json").read_text())
    assert summary["window_s"] == pytest.approx(0.5 / FPS)  # measured from the frame times: half a period
    assert summary["sync"]["discarded_fraction"] == 0.0


def test_fuse_cli_errors(scene, tmp_path, capsys):
    folder, cams, kps, _ = scene
    # option combinations are usage errors (exit 2, issue 17 item 13); a bad folder is an input error
    assert main(["fuse", "--camera", str(cams[0]), "-o", str(tmp_path / "x"), "--quiet"]) == 2
    assert "one --keypoints per --camera" in capsys.readouterr().err
    assert main(["fuse", "-o", str(tmp_path / "x"), "--quiet"]) == 2
    assert "no inputs" in capsys.readouterr().err
    assert main(["fuse", "--track-dir", str(tmp_path), "-o", str(tmp_path / "y"), "--quiet"]) == 3


def test_fuse_track_dirs(scene, tmp_path):
    """Per-camera `occpos track`-style folders (positions.csv, camera.yaml) fused by --track-dir."""
    folder, cams, kps, truth = scene
    dirs = []
    for c, k in zip(cams, kps, strict=True):
        d = tmp_path / c.stem
        assert _fuse_cli([c], [k], d) == 0
        (d / "camera.yaml").write_text(c.read_text())
        dirs += ["--track-dir", str(d)]
    assert main(["fuse", *dirs, "-o", str(tmp_path / "f"), "--quiet"]) == 0
    rows = read_positions(tmp_path / "f" / "positions.csv")
    assert _metrics(rows, truth)["recall"] > 0.8


def _start_aggregator(url, out, cfg, **kw):
    from occpos.app.aggregator import run_aggregator

    stop = threading.Event()
    result: dict = {}

    def target():
        result.update(run_aggregator(url, "occpos/+/people", out, cfg, fps=FPS, progress=False, stop=stop, **kw))

    th = threading.Thread(target=target, daemon=True)
    th.start()
    return th, stop, result


def _run_to_end(nodes, th, stop, settle: float):
    """Run the node threads to their end, let the aggregator settle ``settle`` s, then stop it."""
    for n in nodes:
        n.start()
    for n in nodes:
        n.join(60)
    time.sleep(settle)
    stop.set()
    th.join(30)


def _wait_subscribed(out: Path, timeout=5.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and not (out / "fused.jsonl").exists():
        time.sleep(0.05)
    time.sleep(0.3)


def test_live_equals_offline(scene, broker, tmp_path):
    from occpos.app.edge_node import run_node
    from occpos.camera.model import Camera
    from occpos.estimate.body import BodyModel, default_convention

    folder, cams, kps, _ = scene
    cfg = _file_clock(Config())
    assert _fuse_cli(cams, kps, tmp_path / "offline", "--fps", str(FPS)) == 0
    th, stop, result = _start_aggregator(broker.url, tmp_path / "live", cfg, expected=["c1", "c2", "c3"])
    _wait_subscribed(tmp_path / "live")
    # the body `fuse` picks for these keypoints (their JSONL names the simulated detector's convention)
    nodes = [threading.Thread(target=run_node, args=(Camera.load(c), k, broker.url, cfg,
                                                     BodyModel.default(default_convention(k))),
                              kwargs={"speed": 5.0}) for c, k in zip(cams, kps, strict=True)]
    _run_to_end(nodes, th, stop, settle=0.5)
    assert result["received"] == 3 * 50
    live = (tmp_path / "live" / "positions.csv").read_text()
    offline = (tmp_path / "offline" / "positions.csv").read_text()
    assert live.count("\n") > 50
    assert live == offline
    assert (tmp_path / "live" / "fused.jsonl").read_text() == (tmp_path / "offline" / "fused.jsonl").read_text()
    lat = result["latency_ms"]  # end to end: the nodes' 'captured' -> fused rows written (issue 16)
    assert 0 < lat["p50"] <= lat["p95"] <= lat["p99"] <= lat["max"] < 30_000


def test_live_survives_restart_kill_malformed_jitter_loss(scene, broker, tmp_path):
    from occpos.app.edge_node import NetworkEmulation, run_node
    from occpos.camera.model import Camera
    from occpos.estimate.body import BodyModel
    from occpos.fuse.messages import encode_estimates

    folder, cams, kps, _ = scene
    cfg = _fast_replay(Config())
    cfg.mqtt.max_message_bytes = 20_000
    cfg.mqtt.camera_timeout = 1.0
    cfg.mqtt.reconnect_min, cfg.mqtt.reconnect_max = 0.1, 0.5
    th, stop, result = _start_aggregator(broker.url, tmp_path / "live", cfg, expected=["c1", "c2", "c3"])
    _wait_subscribed(tmp_path / "live")
    body = BodyModel.default()
    bad = [(3, b"not json at all"), (5, b'{"format": "occpos-estimates/9", "camera": "c2"}'),
           (7, encode_estimates("c2", 10_000, 0.0, [], sent=0.0) + b" " * 30_000)]
    net = NetworkEmulation(jitter=0.02, loss=0.1, duplicate=0.1, seed=4)
    t0 = time.time() + 4.0  # every node starts then, stamping frames on the shared clock (NTP-like)
    # the third node is a separate process (the CLI), killed half-way
    n3 = subprocess.Popen([sys.executable, "-m", "occpos.cli", "publish", "--camera", str(cams[2]),
                           "--keypoints", str(kps[2]), "--broker", broker.url, "--speed", "2",
                           "--start-at", repr(t0)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    kw = {"speed": 2.0, "start_at": t0, "time_base": t0}
    n1 = threading.Thread(target=run_node, args=(Camera.load(cams[0]), kps[0], broker.url, cfg, body),
                          kwargs={**kw, "network": net})
    n2 = threading.Thread(target=run_node, args=(Camera.load(cams[1]), kps[1], broker.url, cfg, body),
                          kwargs={**kw, "extra_payloads": bad})
    n1.start()
    n2.start()
    time.sleep(max(0.0, t0 + 0.6 - time.time()))
    broker.restart(down_s=0.3)
    time.sleep(max(0.0, t0 + 1.4 - time.time()))
    n3.kill()
    n3.wait(10)
    n1.join(60)
    n2.join(60)
    time.sleep(1.5)  # > camera_timeout: the silent camera is reported
    stop.set()
    th.join(30)
    s = json.loads((tmp_path / "live" / "summary.json").read_text())
    assert s["dropped"]["malformed"] >= 1 and s["dropped"]["version"] >= 1 and s["dropped"]["oversized"] >= 1
    assert s["reconnects"] >= 1
    assert s["cameras"]["c3"]["messages"] >= 5 and s["cameras"]["c3"]["stale_events"] >= 1
    assert any("stopped publishing" in e for e in s["events"])
    rows = read_positions(tmp_path / "live" / "positions.csv")
    assert rows, "the aggregator produced tracks"
    late = [r for r in rows if r["time"] > t0 + 3.5 and r["cameras"]]
    assert late and all("c3" not in r["cameras"] for r in late), "c1 and c2 carry on after c3 was killed"
    assert np.isfinite([r["x"] for r in rows]).all()


def test_aggregate_cli_with_authentication(scene, auth_broker, tmp_path):
    from fuse_helpers import PASSWORD, USER
    from occpos.app.edge_node import run_node
    from occpos.camera.model import Camera
    from occpos.estimate.body import BodyModel

    folder, cams, kps, _ = scene
    out = tmp_path / "agg"
    agg = subprocess.Popen([sys.executable, "-m", "occpos.cli", "aggregate", "--broker", auth_broker.url,
                            "--topic", "occpos/+/people", "-o", str(out), "--username", USER, "--password", PASSWORD,
                            "--fps", "10", "--duration", "9", "--cameras", "c1,c2", "--publish", "occpos/fused",
                            "--quiet", "--config", str(_fast_replay_file(tmp_path))],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _wait_subscribed(out, timeout=8.0)
    cfg = Config()
    t0 = time.time() + 0.5
    nodes = [threading.Thread(target=run_node, args=(Camera.load(c), k, auth_broker.url, cfg, BodyModel.default()),
                              kwargs={"speed": 4.0, "username": USER, "password": PASSWORD, "start_at": t0,
                                      "time_base": t0}) for c, k in zip(cams[:2], kps[:2], strict=True)]
    for n in nodes:
        n.start()
    for n in nodes:
        n.join(60)
    stdout, stderr = agg.communicate(timeout=30)
    assert agg.returncode == 0, stderr
    assert "received 100 messages from 2 cameras" in stdout
    rows = read_positions(out / "positions.csv")
    assert rows and {"c1;c2"} & {r["cameras"] for r in rows}


def test_occpos_track_publish_feeds_the_aggregator(scene, broker, tmp_path):
    """The real edge node: `occpos track --keypoints ... --publish mqtt://...` (TRACK engineer's command using
    this package's EstimatePublisher) for two cameras, fused live."""
    folder, cams, kps, _ = scene
    cfg = _file_clock(Config())  # `occpos track` on a keypoints file stamps the file's times
    cfg.fuse.max_latency = 5.0  # the two processes start at different times and publish as fast as they can
    th, stop, result = _start_aggregator(broker.url, tmp_path / "live", cfg, expected=["c1", "c2"])
    _wait_subscribed(tmp_path / "live")
    procs = [subprocess.Popen([sys.executable, "-m", "occpos.cli", "track", "--camera", str(c), "--keypoints", str(k),
                               "-o", str(tmp_path / c.stem), "--no-map", "--quiet",
                               "--publish", f"{broker.url}/occpos/{c.stem}/people"],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for c, k in zip(cams[:2], kps[:2], strict=True)]
    for p in procs:
        _, err = p.communicate(timeout=120)
        assert p.returncode == 0, err
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        out = tmp_path / "live" / "fused.jsonl"
        if out.exists() and sum(1 for _ in out.open()) >= 48:
            break
        time.sleep(0.2)
    stop.set()
    th.join(30)
    assert result["received"] == 100 and sum(result["dropped"].values()) == 0
    rows = read_positions(tmp_path / "live" / "positions.csv")
    assert any(r["cameras"] == "c1;c2" for r in rows)
    for c in cams[:2]:  # each node's capture -> handed to the MQTT client
        pub = json.loads((tmp_path / c.stem / "summary.json").read_text())["publish"]
        assert pub["latency_to"] == "handed to the MQTT client" and 0 < pub["latency_ms"]["p50"] < 5_000
    assert result["latency_ms"]["p50"] > 0


def test_track_publish_and_fuse_send_identical_per_camera_messages(scene, broker, tmp_path):
    """One per-camera stage: the payloads `occpos track --publish` sends (received from a real broker) are the
    per-camera messages `occpos fuse` computes for the same keypoints (app.edge_node.camera_messages), field for
    field; only the send and capture (wall clock) times differ."""
    import orjson

    from occpos.app.edge_node import camera_messages
    from occpos.camera.model import Camera
    from occpos.fuse.messages import encode_estimates
    from occpos.fuse.mqtt import Subscriber

    folder, cams, kps, _ = scene
    cfg = Config()
    sub = Subscriber(broker.url, "occpos/c1/people", cfg.mqtt)
    assert sub.wait_connected(10)
    try:
        assert main(["track", "--camera", str(cams[0]), "--keypoints", str(kps[0]), "-o", str(tmp_path / "t"),
                     "--no-map", "--quiet", "--publish", f"{broker.url}/occpos/c1/people"]) == 0
        got: list[dict] = []
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and len(got) < 50:
            got += [orjson.loads(item.payload) for item in sub.get_batch(timeout=0.2)]
    finally:
        sub.close()
    for g in got:  # wall clocks: the send time and the capture (keypoints line read) time, in this order
        assert g["captured"] <= g.pop("sent") and abs(g.pop("captured") - time.time()) < 60
    want = [orjson.loads(encode_estimates(m.camera, m.frame, m.time, m.estimates))
            for m in camera_messages(Camera.load(cams[0]), kps[0], None, cfg)]
    assert len(want) == 50 and sum(len(w["people"]) for w in want) > 40
    assert got == want


def test_flood_of_bad_timestamps_and_forged_cameras_keeps_the_valid_traffic(scene, broker, tmp_path):
    """Three live nodes plus, per frame of two of them, five messages with bad times (1e12 on the next frame's
    number, 1e308, an hour ahead, a year behind, -1 s) and one claiming another camera on the node's topic.
    One 1e12 message used to make the aggregator drop about two thirds of the later traffic as late, and 1e308
    killed it (OverflowError in the Kalman prediction); now every bad one is counted and dropped before the
    synchroniser, and >= 99 % of the valid messages are used."""
    from fuse_helpers import make_estimate
    from occpos.app.edge_node import run_node
    from occpos.camera.model import Camera
    from occpos.estimate.body import BodyModel
    from occpos.fuse.messages import encode_estimates

    folder, cams, kps, _ = scene
    cfg = Config()  # the default receive-clock checks: the nodes publish in real time
    cfg.fuse.max_latency = 2.0  # a loaded 2-core machine must not turn slow delivery into losses here
    t0 = time.time() + 3.0
    th, stop, result = _start_aggregator(broker.url, tmp_path / "live", cfg, expected=["c1", "c2", "c3"])
    _wait_subscribed(tmp_path / "live")

    def flood(cam):
        bad = []
        for k in range(50):
            t = t0 + k / FPS
            bad += [(k, encode_estimates(cam, k + 1, 1e12, [])), (k, encode_estimates(cam, 10_000 + k, 1e308, [])),
                    (k, encode_estimates(cam, 20_000 + k, t + 3600, [])),
                    (k, encode_estimates(cam, 30_000 + k, t - 365 * 86400, [])),
                    (k, encode_estimates(cam, 40_000 + k, -1.0, [])),
                    (k, encode_estimates("someone_else", k, t, [make_estimate([0.0, 0.0], camera="someone_else")]))]
        return bad

    body = BodyModel.default()
    kw = {"speed": 1.0, "start_at": t0, "time_base": t0}
    nodes = [threading.Thread(target=run_node, args=(Camera.load(c), k, broker.url, cfg, body),
                              kwargs={**kw, "extra_payloads": flood(Camera.load(c).name) if i < 2 else ()})
             for i, (c, k) in enumerate(zip(cams, kps, strict=True))]
    _run_to_end(nodes, th, stop, settle=1.0)
    assert result, "the aggregator ran to the end"
    valid = 3 * 50
    used = sum(result["sync"]["used"].values())
    assert result["dropped"]["bad_time"] == 2 * 50 * 5
    assert result["dropped"]["identity"] == 2 * 50
    assert result["received"] == valid + 2 * 50 * 6
    assert used >= 0.99 * valid, (used, result["sync"])
    assert set(result["cameras"]) == {"c1", "c2", "c3"}, "no camera invented by a forged message"
    rows = read_positions(tmp_path / "live" / "positions.csv")
    assert rows and all(t0 - 1 < r["time"] < t0 + 6 for r in rows)


def test_input_check_allow_list_and_topic_binding():
    from occpos.app.aggregator import InputCheck
    from occpos.fuse.messages import CameraMessage

    cfg = Config()
    now = 1_765_569_600.0
    irl = CameraMessage("irl", 0, now - 0.1)
    other = CameraMessage("someone_else", 0, now - 0.1)
    check = InputCheck("occpos/+/people", cfg)
    assert check.problem(irl, "occpos/irl/people", now) is None
    assert check.problem(other, "occpos/irl/people", now)[0] == "identity"  # used to be fused as a new camera
    assert InputCheck("occpos/#", cfg).problem(other, "occpos/irl/people", now)[0] == "identity"
    assert InputCheck("occpos/#", cfg).problem(irl, "occpos/irl/people", now) is None
    cfg.mqtt.bind_topic = False
    assert InputCheck("occpos/+/people", cfg).problem(other, "occpos/irl/people", now) is None
    cfg.mqtt.cameras = ["irl", "c2"]
    assert InputCheck("occpos/+/people", cfg).problem(other, "occpos/irl/people", now)[0] == "identity"
    assert InputCheck("occpos/+/people", cfg).problem(irl, "occpos/irl/people", now) is None
    ahead, behind = CameraMessage("irl", 1, now + 2.5), CameraMessage("irl", 2, now - 601)
    assert check.problem(ahead, "occpos/irl/people", now)[0] == "bad_time"
    assert check.problem(behind, "occpos/irl/people", now)[0] == "bad_time"
    cfg.fuse.max_clock_skew = cfg.fuse.max_message_age = 0.0
    assert InputCheck("occpos/+/people", cfg).problem(behind, "occpos/irl/people", now) is None


def test_config_keys_of_the_network_checks(tmp_path):
    from occpos.config import config_from_dict
    from occpos.errors import InputError

    cfg = config_from_dict({"mqtt": {"cameras": ["c1", "c2"], "tls_cert": "a.pem"}, "fuse": {"max_clock_skew": 0.5}})
    assert cfg.mqtt.cameras == ["c1", "c2"] and cfg.fuse.max_clock_skew == 0.5
    for bad, key in (({"mqtt": {"cameras": ["c1", ""]}}, "mqtt.cameras"), ({"mqtt": {"cameras": [1]}}, "mqtt.cameras"),
                     ({"mqtt": {"cameras": ["a", "a"]}}, "mqtt.cameras"),
                     ({"fuse": {"max_clock_skew": -1}}, "fuse.max_clock_skew"),
                     ({"fuse": {"max_message_age": float("nan")}}, "fuse.max_message_age"),
                     ({"mqtt": {"flush_timeout": -1}}, "mqtt.flush_timeout")):
        with pytest.raises(InputError, match=key):
            config_from_dict(bad)


def test_aggregate_cli_refuses_a_malformed_topic_filter(tmp_path, capsys):
    """`aggregate --topic 'a/#/b'` printed a paho traceback and kept running: a usage error (exit 2), one line."""
    for args in (["--topic", "a/#/b"], ["--topic", "occpos/+x/people"], ["--publish", "occpos/+/fused"]):
        code = main(["aggregate", "--broker", "mqtt://127.0.0.1:1", "-o", str(tmp_path / "o"), "--quiet", *args])
        err = capsys.readouterr().err
        assert code == 2 and err.count("\n") == 1 and err.startswith("occpos: error: --"), err
    assert not (tmp_path / "o").exists()


def test_publish_cli_without_broker_is_exit_4(scene, tmp_path, capsys):
    """No broker: exit 4 with one line (it printed 'sent 40, dropped 0' and exited 0 with nothing delivered)."""
    folder, cams, kps, _ = scene
    t0 = time.monotonic()
    code = main(["publish", "--camera", str(cams[0]), "--keypoints", str(kps[0]), "--speed", "0",
                 "--broker", f"mqtt://127.0.0.1:{free_port()}", "--connect-timeout", "1"])
    err = capsys.readouterr().err
    assert code == 4 and "no connection within 1 s; nothing published" in err and err.count("\n") == 1
    assert time.monotonic() - t0 < 10


def test_publish_cli_counts_what_the_broker_never_acknowledged(scene, broker, tmp_path, capsys):
    """The broker disappears after the connection: what it did not acknowledge by the end (mqtt.flush_timeout)
    is counted as undelivered and the exit code is 4."""
    folder, cams, kps, _ = scene
    cfg_file = tmp_path / "cfg.yaml"
    cfg_file.write_text("mqtt:\n  flush_timeout: 1.0\n  reconnect_min: 0.1\n  reconnect_max: 0.2\n")
    killer = threading.Timer(0.6, broker.stop)
    killer.start()
    code = main(["publish", "--camera", str(cams[0]), "--keypoints", str(kps[0]), "--speed", "2",
                 "--broker", broker.url, "--config", str(cfg_file)])
    killer.join()
    out, err = capsys.readouterr()
    assert code == 4, (out, err)
    sent = int(out.split("published ")[1].split()[0])
    delivered = int(out.split(": ")[1].split()[0])
    undelivered = int(out.split("delivered, ")[1].split()[0])
    assert 0 < delivered < 50 and undelivered > 0 and delivered + undelivered == sent
    assert err.strip().splitlines()[-1].startswith("occpos: error: broker ")


def test_cli_client_certificates(scene, mtls_broker, tmp_path):
    """--tls-ca/--tls-cert/--tls-key on `occpos publish` and `occpos aggregate` against a broker requiring
    client certificates; every message delivered and received."""
    folder, cams, kps, _ = scene
    pki = mtls_broker.pki
    out = tmp_path / "agg"
    agg = subprocess.Popen([sys.executable, "-m", "occpos.cli", "aggregate", "--broker", mtls_broker.url,
                            "-o", str(out), "--fps", "10", "--duration", "6", "--cameras", "c1", "--quiet",
                            "--config", str(_fast_replay_file(tmp_path)),
                            "--tls-ca", str(pki["ca"]), "--tls-cert", str(pki["aggregator"]),
                            "--tls-key", str(pki["aggregator_key"])],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _wait_subscribed(out, timeout=8.0)
    pub = subprocess.run([sys.executable, "-m", "occpos.cli", "publish", "--camera", str(cams[0]), "--keypoints",
                          str(kps[0]), "--broker", mtls_broker.url, "--speed", "4", "--tls-ca", str(pki["ca"]),
                          "--tls-cert", str(pki["c1"]), "--tls-key", str(pki["c1_key"])],
                         capture_output=True, text=True, timeout=60)
    assert pub.returncode == 0, pub.stderr
    assert "50 delivered, 0 undelivered, 0 dropped" in pub.stdout
    stdout, stderr = agg.communicate(timeout=30)
    assert agg.returncode == 0, stderr
    assert "received 50 messages from 1 cameras" in stdout
    assert "disconnected" not in stderr and "without TLS" not in stderr
