"""The console in-process on a real server: zones and writes, video, the WebSocket, metrics, address errors.

The zone live consumer (occpos.app.zone_live, issue 14) is built in parallel; :class:`ZonesStandIn` has its
interface (zone_file, last, recent_events, separation_in_use, set_active, reset_interlock) over the real
ZoneMonitor, so the decisions shown are real ones.
"""

from __future__ import annotations

import json
import socket
import time
import urllib.error
import urllib.request
from collections import deque

import cv2
import numpy as np
import pytest
from prometheus_client.parser import text_string_to_metric_families
from web_helpers import CHROMIUM, Browser, first_jpeg, get, post

from occpos.app.live import CameraStatus, LiveFrame
from occpos.app.web.address import parse_address
from occpos.app.web.launch import load_token, open_console
from occpos.config import WebConfig
from occpos.errors import InputError, SourceError
from occpos.track.tracker import TrackOutput
from occpos.zones.decision import People
from occpos.zones.spec import parse_zones
from occpos.zones.state import ZoneMonitor

TOKEN = "s3cret-token-0123456789"
ZONES = {"format": "occpos-zones/1", "approach_speed": 2.0, "stop_time": 0.5, "response_time": 0.25,
         "intrusion": 0.0, "confidence": 0.95, "restart_delay": 0.0, "max_age": 0.5,
         "zones": [{"name": "press", "polygon": [[0, 0], [2, 0], [2, 2], [0, 2]], "warning_margin": 1.0},
                   {"name": "robot", "polygon": [[6, 6], [8, 6], [8, 8], [6, 8]], "warning_margin": 0.5}]}


class ZonesStandIn:
    """The zone live consumer's interface over a real ZoneMonitor (the real consumer is not merged yet)."""

    def __init__(self) -> None:
        self.zone_file = parse_zones(ZONES, "zones.yaml")
        self.monitor = ZoneMonitor(self.zone_file)
        self.last = None
        self.recent_events: deque = deque(maxlen=100)
        self.active: list[str] | None = None
        self.resets: list[str] = []

    def update(self, f: LiveFrame) -> None:
        people = People(np.array([r.track_id for r in f.rows], int),
                        np.array([[r.x, r.y] for r in f.rows], float).reshape(-1, 2),
                        np.array([r.cov for r in f.rows], float).reshape(-1, 2, 2),
                        np.array([r.predicted for r in f.rows], bool))
        self.last = self.monitor.step(f.frame, f.time, people)
        self.recent_events.extend(self.last.events)

    def separation_in_use(self) -> float:
        return self.zone_file.separation

    def set_active(self, names: list[str]) -> None:
        self.active = list(names)

    def reset_interlock(self, zone: str) -> None:
        self.resets.append(zone)

    def close(self) -> None:
        pass


def row(frame: int, tid: int, x: float, y: float, predicted: bool = False) -> TrackOutput:
    return TrackOutput(frame=frame, time=frame / 10, track_id=tid, x=x, y=y, z=0.0, cov=np.diag([0.01, 0.02]),
                       vx=0.5, vy=0.0, speed=0.5, heading=0.0, state="moving", height=1.75, height_known=True,
                       n_used=12, predicted=predicted, method="wmean")


@pytest.fixture
def console(tmp_path, thesis_camera):
    tok = tmp_path / "token"
    tok.write_text(TOKEN + "\n")
    zones = ZonesStandIn()
    c = open_console("127.0.0.1:0", WebConfig(token_file=str(tok), video_fps=50), [thesis_camera], zones=zones)
    c.zones_standin = zones
    yield c
    c.close()


def push(c, frame: int, rows, image=None, status=None, capture_time=None) -> None:
    f = LiveFrame(frame, frame / 10, capture_time, rows, cameras=[status or CameraStatus("irl")], image=image,
                  camera_name="irl")
    c.zones_standin.update(f)
    c.update(f)


def test_zone_states_events_and_metrics(console):
    url = console.server.url
    push(console, 0, [row(0, 1, 1.0, 1.0), row(0, 2, 4.5, 4.5)])
    push(console, 1, [row(1, 1, 1.0, 1.0), row(1, 2, 4.5, 4.5, predicted=True)], capture_time=time.time() - 0.08)
    st = json.loads(get(url + "api/state")[1])
    zones = {z["name"]: z for z in st["zones"]}
    decided = {d.zone: d for d in console.zones_standin.last.decisions}
    assert zones["press"]["state"] == decided["press"].state == "protective"   # track 1 inside the press zone
    assert zones["robot"]["min_margin"] == pytest.approx(decided["robot"].min_margin, abs=1e-4)
    assert [p["cameras"] for p in st["people"]] == [["irl"], []]   # a coasting row has no contributing camera
    cam = st["health"]["cameras"][0]
    assert 0.07 < cam["latency_p50"] < 1.0   # 80 ms before the console saw it (+ this loaded machine's delay)
    events = json.loads(get(url + "api/events")[1])["events"]
    assert [e["zone"] for e in events if e["state"] == "protective"] == ["press"]
    fams = {f.name: f for f in text_string_to_metric_families(get(url + "metrics")[1].decode())}
    on = {(s.labels["zone"], s.labels["state"]) for s in fams["occpos_zone_state"].samples if s.value == 1}
    assert on == {("press", "protective"), ("robot", decided["robot"].state)}
    assert fams["occpos_latency_seconds"].samples[-1].value > 0   # _sum
    scene = json.loads(get(url + "api/scene")[1])
    assert [z["name"] for z in scene["zones"]] == ["press", "robot"] and scene["separation"] == 1.5
    x0, y0, x1, y1 = scene["extent"]
    assert x0 <= -2.5 and y0 <= -2.5 and x1 >= 10.0 and y1 >= 10.0   # zones grown by S + margin, + 0.5 m


def test_writes_need_the_token(console):
    url = console.server.url
    push(console, 0, [row(0, 1, 1.0, 1.0)])
    assert post(url + "api/zones/active", {"zones": ["robot"]})[0] == 401
    assert post(url + "api/zones/active", {"zones": ["robot"]}, token=TOKEN[:-1] + "X")[0] == 401
    assert post(url + "api/zones/active", {"zones": ["nope"]}, token=TOKEN)[0] == 400
    assert post(url + "api/zones/active", {"zones": "robot"}, token=TOKEN)[0] == 400
    assert post(url + "api/zones/active", {"zones": ["x" * 20000]}, token=TOKEN)[0] == 400  # body too large
    assert console.zones_standin.active is None
    assert post(url + "api/zones/active", {"zones": ["robot"]}, token=TOKEN) == (200, {"active": ["robot"]})
    assert console.zones_standin.active == ["robot"]
    assert post(url + "api/zones/press/reset", {})[0] == 401
    assert post(url + "api/zones/nope/reset", {}, token=TOKEN)[0] == 404
    assert post(url + "api/zones/press/reset", {}, token=TOKEN)[0] == 200
    assert console.zones_standin.resets == ["press"]
    assert get(url + "api/zones/active")[0] == 405   # writes are POST only


def test_video_is_mjpeg_with_the_overlay(console, thesis_camera):
    url = console.server.url
    assert get(url + "video/irl")[0] == 404   # no image yet
    w, h = thesis_camera.image_size
    image = np.full((h, w, 3), 90, np.uint8)
    push(console, 0, [row(0, 1, 4.0, 5.5)], image=image)
    assert json.loads(get(url + "api/scene")[1])["video"] == ["irl"]
    ctype, jpeg = first_jpeg(url + "video/irl")
    assert ctype.startswith("multipart/x-mixed-replace; boundary=")
    img = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
    assert img.shape == (h, w, 3)
    u, v = thesis_camera.project(np.array([4.0, 5.5, 0.0]))[0]
    dot = img[int(round(v)), int(round(u))].astype(int)
    assert np.abs(dot - [180, 119, 31]).max() < 40   # track 1's colour (BGR) at its floor position's pixel
    assert np.abs(img[10, 10].astype(int) - 90).max() < 10   # elsewhere the frame itself
    assert get(url + "video/other")[0] == 404


def test_websocket_pushes_each_frame_and_ends_with_the_job(console):
    from websockets.sync.client import connect

    url = console.server.url.replace("http://", "ws://") + "ws"
    push(console, 0, [row(0, 1, 1.0, 1.0)])
    with connect(url, open_timeout=10) as ws:
        assert json.loads(ws.recv(timeout=10))["frame"] == 0
        for k in range(1, 200):
            push(console, k, [row(k, 1, 1.0 + k / 100, 1.0)])
        frames = []
        while not frames or frames[-1] != 199:
            frames.append(json.loads(ws.recv(timeout=10))["frame"])
        assert frames == sorted(frames) and len(frames) <= 199   # in order, newest last, never a backlog replay
        console.close()
        with pytest.raises(Exception) as exc:   # the job ended: 1001 going away
            ws.recv(timeout=10)
        assert "1001" in str(exc.value)


def test_port_in_use_and_bad_addresses(thesis_camera, tmp_path):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen(1)
        port = s.getsockname()[1]
        with pytest.raises(SourceError, match=f"--web 127.0.0.1:{port}: cannot listen"):
            open_console(f"127.0.0.1:{port}", WebConfig(), [thesis_camera])
    for bad in ("127.0.0.1", "127.0.0.1:99999", "127.0.0.1:http", "no-such-host.invalid:8080", ":"):
        with pytest.raises(InputError, match="--web: expected HOST:PORT"):
            parse_address(bad)
    assert parse_address(":8080").host == "127.0.0.1" and parse_address("8080").port == 8080
    assert parse_address("[::1]:0").url(5) == "http://[::1]:5/"
    short = tmp_path / "t"
    short.write_text("short")
    with pytest.raises(InputError, match="web.token_file: expected a token of at least 16"):
        load_token(str(short))
    with pytest.raises(InputError, match="cannot read the token"):
        load_token(str(tmp_path / "missing"))


def test_a_foreign_host_header_is_refused(console):
    """DNS rebinding: a page served from elsewhere that resolves its name to 127.0.0.1 names its own Host."""
    url = console.server.url
    push(console, 0, [row(0, 1, 1.0, 1.0)])
    req = urllib.request.Request(url + "api/state", headers={"Host": "attacker.example"})
    with pytest.raises(urllib.error.HTTPError) as exc:
        urllib.request.urlopen(req, timeout=10)
    assert exc.value.code == 400
    req = urllib.request.Request(url + "api/state", headers={"Host": f"localhost:{console.server.port}"})
    with urllib.request.urlopen(req, timeout=10) as r:
        assert r.status == 200


STATE_RGB = {"clear": (46, 125, 50), "warning": (239, 108, 0), "protective": (198, 40, 40), "fault": (106, 27, 154)}


@pytest.mark.skipif(CHROMIUM is None, reason="chromium not installed (Debian package 'chromium')")
def test_chromium_shows_zones_by_state_and_the_camera_image(console, thesis_camera, tmp_path):
    w, h = thesis_camera.image_size
    image = np.full((h, w, 3), 90, np.uint8)
    for k in range(3):
        push(console, k, [row(k, 1, 1.0, 1.0), row(k, 2, 4.5, 4.5), row(k, 3, 30.0, 30.0)], image=image)
    decided = {d.zone: d.state for d in console.zones_standin.last.decisions}
    browser = Browser(tmp_path / "profile")
    try:
        browser.call("Page.navigate", url=console.server.url)
        browser.wait_js("window.occpos && occpos.drawn !== null && document.querySelector('#videos img') !== null"
                        " && document.querySelector('#videos img').naturalWidth > 0")
        got = browser.js("""(() => { occpos.hold = true;
            const r = document.getElementById('map').getBoundingClientRect();
            return {press: occpos.toPage(1.8, 0.2), robot: occpos.toPage(7.8, 6.2), far: occpos.toPage(30, 30),
                    canvas: [r.left, r.top, r.right, r.bottom], far_colour: occpos.colour(3),
                    states: [...document.querySelectorAll('#zones td.state')].map(td => td.textContent),
                    img: document.querySelector('#videos img').naturalWidth}; })()""")
        shot = browser.screenshot()
        errors = browser.errors()
    finally:
        browser.close()
    assert not errors, errors
    assert got["img"] == w                      # the MJPEG stream reached the page
    assert got["states"] == [decided["press"], decided["robot"]]
    # a person beyond the cameras' and zones' extent: the map grows to show it
    u, v = got["far"]
    left, top, right, bottom = got["canvas"]
    assert left < u < right and top < v < bottom
    c = got["far_colour"]
    want = np.array([int(c[5:7], 16), int(c[3:5], 16), int(c[1:3], 16)])
    assert np.abs(shot[int(round(v)), int(round(u))].astype(int) - want).max() <= 12
    for zone in ("press", "robot"):
        u, v = (int(round(c)) for c in got[zone])
        # drawn at 55 % over lighter tints of itself (and white or the coverage's light blue): the blend keeps the
        # state's hue, so the nearest hue among the state colours must be the zone's state
        hue = _hue(shot[v, u])
        nearest = min(STATE_RGB, key=lambda s: _hue_distance(hue, _hue(np.array(STATE_RGB[s][::-1]))))
        assert nearest == decided[zone], (zone, decided[zone], shot[v, u])


def _hue(bgr) -> float:
    """Hue (deg, 0-360) of one BGR pixel."""
    return 2.0 * float(cv2.cvtColor(np.uint8([[bgr]]), cv2.COLOR_BGR2HSV)[0, 0, 0])


def _hue_distance(a: float, b: float) -> float:
    return min(abs(a - b), 360 - abs(a - b))


def test_clients_beyond_max_clients_are_turned_away(thesis_camera):
    from websockets.exceptions import ConnectionClosed
    from websockets.sync.client import connect

    c = open_console("127.0.0.1:0", WebConfig(max_clients=1), [thesis_camera])
    try:
        c.update(LiveFrame(0, 0.0, None, [row(0, 1, 1.0, 1.0)], camera_name="irl",
                           image=np.zeros((thesis_camera.image_size[1], thesis_camera.image_size[0], 3), np.uint8)))
        url = c.server.url.replace("http://", "ws://") + "ws"
        with connect(url, open_timeout=10) as first:
            assert json.loads(first.recv(timeout=10))["frame"] == 0
            with connect(url, open_timeout=10) as second, pytest.raises(ConnectionClosed) as exc:
                second.recv(timeout=10)
            assert exc.value.rcvd is not None and exc.value.rcvd.code == 1013
            assert get(c.server.url + "video/irl")[0] == 503
    finally:
        c.close()


def test_health_of_fused_cameras_counts_only_fresh_messages():
    """aggregate: a camera counts as delivering when its last message is newer; one never heard from does not."""
    from occpos.app.web.state import Health

    now = [1000.0]
    health = Health(clock=lambda: now[0])
    for k in range(11):
        now[0] = 1000.0 + 0.1 * k
        cams = [CameraStatus("c1", last_time=now[0] - 0.01), CameraStatus("c2", last_time=990.0, state="stale"),
                CameraStatus("c3", state="lost")]
        health.observe(LiveFrame(k, 0.1 * k, now[0] - 0.05, [], cameras=cams))
    got = {c["name"]: c for c in health.cameras_json()}
    assert got["c1"]["fps"] == pytest.approx(10.0) and got["c1"]["latency_p50"] == pytest.approx(0.05)
    assert got["c1"]["last_frame_age"] == pytest.approx(0.01)
    assert got["c2"]["fps"] is None and got["c2"]["last_frame_age"] == pytest.approx(11.0)
    assert got["c2"]["latency_p50"] == pytest.approx(0.05)   # its one message, in the first window
    assert got["c3"]["fps"] is None and got["c3"]["last_frame_age"] is None and got["c3"]["state"] == "lost"


def test_zone_view_between_frames_and_refused_writes(console):
    """The real zone consumer also keeps a ``view`` (its outputs' states, with the watchdog's faults between
    frames and 'inactive'): the console shows it without a new frame, on /api/state, /metrics and the WebSocket
    heartbeat. A refused reset (the interlock does not hold the zone) is 409; its own set_active check is 400."""
    from types import SimpleNamespace

    from websockets.sync.client import connect

    url = console.server.url
    z = console.zones_standin
    push(console, 0, [row(0, 1, 1.0, 1.0)])
    with connect(url.replace("http://", "ws://") + "ws", open_timeout=10) as ws:
        assert [s["state"] for s in json.loads(ws.recv(timeout=10))["zones"]] == ["protective", "clear"]
        z.view = SimpleNamespace(zones=(SimpleNamespace(name="press", state="fault", min_margin=float("nan")),
                                        SimpleNamespace(name="robot", state="inactive", min_margin=3.0)))
        t0 = time.monotonic()
        beat = json.loads(ws.recv(timeout=10))     # no frame: the heartbeat (1 s)
        assert 0.5 < time.monotonic() - t0 < 5.0
    want = [{"name": "press", "state": "fault", "min_margin": None},
            {"name": "robot", "state": "inactive", "min_margin": 3.0}]
    assert beat["frame"] == 0 and beat["zones"] == want
    assert json.loads(get(url + "api/state")[1])["zones"] == want
    fams = {f.name: f for f in text_string_to_metric_families(get(url + "metrics")[1].decode())}
    on = {(s.labels["zone"], s.labels["state"]) for s in fams["occpos_zone_state"].samples if s.value == 1}
    assert on == {("press", "fault"), ("robot", "inactive")}
    z.reset_interlock = lambda zone: False
    assert post(url + "api/zones/press/reset", {}, token=TOKEN)[0] == 409

    def refuse(names):
        raise InputError("active zones: press: expected ...")
    z.set_active = refuse
    assert post(url + "api/zones/active", {"zones": ["press"]}, token=TOKEN) == \
        (400, {"error": "active zones: press: expected ..."})


def test_video_clients_give_their_place_back(thesis_camera):
    c = open_console("127.0.0.1:0", WebConfig(max_clients=1), [thesis_camera])
    try:
        w, h = thesis_camera.image_size
        c.update(LiveFrame(0, 0.0, None, [], camera_name="irl", image=np.zeros((h, w, 3), np.uint8)))
        for _ in range(3):   # one client at a time, each leaving after its first frame
            assert first_jpeg(c.server.url + "video/irl")[1][:2] == b"\xff\xd8"
            t_end = time.monotonic() + 10
            while c.hub.clients and time.monotonic() < t_end:
                time.sleep(0.05)
            assert c.hub.clients == 0
    finally:
        c.close()
