"""The zone outputs with real clients: pymodbus, asyncua and mosquitto_sub on a real Mosquitto."""

from __future__ import annotations

import asyncio
import json
import shutil
import signal
import socket
import subprocess
import sys
import time

import pytest

from fuse_helpers import free_port
from occpos.app.zone_mqtt import ZoneMqtt
from occpos.config import MqttConfig, ZonesConfig
from occpos.errors import SourceError
from occpos.zones.modbus_server import ModbusZones
from occpos.zones.opcua_server import OpcUaZones
from occpos.zones.view import ZoneStatus, ZoneView

NAMES = ["press", "robot", "door"]
MOSQUITTO_SUB = shutil.which("mosquitto_sub") or "/usr/bin/mosquitto_sub"


def view(states: list[str], seq: int = 7, active: tuple[str, ...] = tuple(NAMES)) -> ZoneView:
    zones = tuple(ZoneStatus(n, s, 0.5 * k, k, f"because {n}", 42) for k, (n, s)
                  in enumerate(zip(NAMES, states, strict=True)))
    return ZoneView(seq, 1_700_000_000.25, zones, 1.5, active)


@pytest.fixture
def busy_port():
    """A port this test holds open (listening), to check 'port in use' errors."""
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen()
    yield s.getsockname()[1]
    s.close()


# ---------------------------------------------------------------------------------------------- Modbus
def test_modbus_coils_and_registers_with_a_pymodbus_client():
    from pymodbus.client import ModbusTcpClient

    port = free_port()
    srv = ModbusZones(f"127.0.0.1:{port}", NAMES)
    try:
        client = ModbusTcpClient("127.0.0.1", port=port)
        assert client.connect()
        assert client.read_coils(0, count=3).bits[:3] == [False] * 3  # before the first view: fault
        assert client.read_holding_registers(0, count=4).registers == [0, 0, 0, 0]
        srv.update(view(["clear", "warning", "fault"], seq=65537), [])
        assert client.read_coils(0, count=3).bits[:3] == [True, False, False]
        assert client.read_holding_registers(0, count=4).registers == [3, 2, 0, 1]  # codes + heartbeat mod 2^16
        srv.update(view(["protective", "clear", "inactive"]), [])
        assert client.read_coils(0, count=3).bits[:3] == [False, True, False]
        assert client.read_holding_registers(0, count=3).registers == [1, 3, 4]
        assert client.write_coil(0, True).isError()  # read-only
        assert client.write_register(0, 3).isError()
        assert client.read_holding_registers(0, count=3).registers == [1, 3, 4]
        client.close()
    finally:
        srv.close()


def test_modbus_port_in_use_is_a_source_error(busy_port):
    with pytest.raises(SourceError, match=f"--modbus 127.0.0.1:{busy_port}: cannot serve"):
        ModbusZones(f"127.0.0.1:{busy_port}", NAMES)


# ---------------------------------------------------------------------------------------------- OPC UA
def _client(url: str, user: str | None, password: str | None):
    from asyncua import Client

    client = Client(url)
    if user is not None:
        client.set_user(user)
        client.set_password(password or "")
    return client


async def _read_zone(url: str, name: str, user: str | None = None, password: str | None = None) -> dict:
    async with _client(url, user, password) as client:
        idx = await client.get_namespace_index("urn:occpos:zones")
        out = {}
        for var in ("State", "StateCode", "Margin", "HeartbeatCounter", "LastUpdate", "Reason"):
            out[var] = await client.get_node(f"ns={idx};s=zones.{name}.{var}").read_value()
        out["ActiveZones"] = await client.get_node(f"ns={idx};s=zones.ActiveZones").read_value()
        return out


async def _write_active(url: str, value, user: str | None = None, password: str | None = None) -> None:
    from asyncua import ua

    async with _client(url, user, password) as client:
        idx = await client.get_namespace_index("urn:occpos:zones")
        await client.get_node(f"ns={idx};s=zones.ActiveZones").write_value(value, ua.VariantType.String)


def _wait_for(cond, timeout: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(0.05)
    return False


def test_opcua_states_and_protected_active_zones_with_an_asyncua_client():
    from asyncua import ua

    port = free_port()
    url = f"opc.tcp://127.0.0.1:{port}"
    written: list[list[str]] = []
    srv = OpcUaZones(url, NAMES, ZonesConfig(opcua_user="plc", opcua_password="pw-123"), on_active=written.append)
    try:
        srv.update(view(["clear", "protective", "fault"]), [])
        assert _wait_for(lambda: asyncio.run(_read_zone(url, "robot"))["State"] == "protective")
        got = asyncio.run(_read_zone(url, "robot"))  # anonymous: may read
        assert got["StateCode"] == 1 and got["Margin"] == 0.5 and got["HeartbeatCounter"] == 7
        assert got["Reason"] == "because robot" and got["ActiveZones"] == NAMES
        assert abs(got["LastUpdate"].timestamp() - 1_700_000_000.25) < 1e-3
        with pytest.raises(ua.UaStatusCodeError):  # anonymous may not write
            asyncio.run(_write_active(url, ["press"]))
        with pytest.raises(Exception, match="BadUserAccessDenied|AccessDenied|Bad"):  # wrong password
            asyncio.run(_read_zone(url, "press", "plc", "wrong"))
        asyncio.run(_write_active(url, ["press"], "plc", "pw-123"))
        assert _wait_for(lambda: written == [["press"]])
        srv.update(view(["clear", "protective", "fault"], seq=8, active=("press",)), [])  # as ZoneLive would
        asyncio.run(_write_active(url, ["press", "nope"], "plc", "pw-123"))  # not a zone: set back
        assert _wait_for(lambda: asyncio.run(_read_zone(url, "press"))["ActiveZones"] == ["press"])
        assert written == [["press"]]
    finally:
        srv.close()


def test_opcua_port_in_use_is_a_source_error(busy_port):
    with pytest.raises(SourceError, match="--opcua opc.tcp://127.0.0.1:.*: cannot serve"):
        OpcUaZones(f"opc.tcp://127.0.0.1:{busy_port}", NAMES, ZonesConfig())


# ---------------------------------------------------------------------------------------------- MQTT
def _sub(broker, topic: str, count: int, timeout: float = 5.0) -> list[tuple[str, dict]]:
    """mosquitto_sub: ``count`` messages (retained ones first) on ``topic`` -> [(topic, payload)]."""
    out = subprocess.run([MOSQUITTO_SUB, "-h", "127.0.0.1", "-p", str(broker.port), "-t", topic, "-v",
                          "-C", str(count), "-W", str(int(timeout))], capture_output=True, text=True,
                         timeout=timeout + 5)
    msgs = []
    for line in out.stdout.splitlines():
        t, _, payload = line.partition(" ")
        msgs.append((t, json.loads(payload)))
    return msgs


def test_mqtt_retained_states_events_and_heartbeat(broker):
    pub = ZoneMqtt(broker.url, NAMES, MqttConfig(), ZonesConfig(topic_prefix="site1", heartbeat=0.2))
    try:
        pub.update(view(["clear", "warning", "fault"]), [{"zone": "robot", "state": "warning", "seq": 3}])
        time.sleep(0.3)
        msgs = dict(_sub(broker, "site1/zones/+/state", 4))  # retained: 3 zones + _all
        assert msgs["site1/zones/_all/state"]["state"] == "running"
        robot = msgs["site1/zones/robot/state"]
        assert (robot["state"], robot["min_margin"], robot["seq"], robot["time"]) == ("warning", 0.5, 7,
                                                                                       1_700_000_000.25)
        beats = _sub(broker, "site1/zones/heartbeat", 3, timeout=3)
        seqs = [b["seq"] for _, b in beats]
        assert len(seqs) == 3 and seqs == sorted(seqs)
    finally:
        pub.close()
    msgs = dict(_sub(broker, "site1/zones/+/state", 4))
    assert msgs["site1/zones/_all/state"]["state"] == "fault"  # a clean end leaves fault too


KILLED = """
import sys, time
from occpos.app.zone_mqtt import ZoneMqtt
from occpos.config import MqttConfig, ZonesConfig
from occpos.zones.view import ZoneStatus, ZoneView
pub = ZoneMqtt(sys.argv[1], ["press"], MqttConfig(), ZonesConfig(topic_prefix="killed"))
pub.update(ZoneView(1, time.time(), (ZoneStatus("press", "clear", 3.0, 1, "ok", 1),), 1.5, ("press",)), [])
time.sleep(0.5)
print("ready", flush=True)
time.sleep(60)
"""


def test_mqtt_last_will_turns_every_zone_to_fault_on_sigkill(broker, tmp_path):
    proc = subprocess.Popen([sys.executable, "-c", KILLED, broker.url], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "ready"
        before = dict(_sub(broker, "killed/zones/+/state", 2))
        assert before["killed/zones/_all/state"]["state"] == "running"
        assert before["killed/zones/press/state"]["state"] == "clear"
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=5)
        time.sleep(0.5)
        after = dict(_sub(broker, "killed/zones/+/state", 2))
        will = after["killed/zones/_all/state"]
        assert will["state"] == "fault" and will["reason"].startswith("last will")
    finally:
        proc.kill()
        proc.wait()


def test_open_zone_live_wires_opcua_control_and_modbus(tmp_path):
    """The job's factory: an OPC UA user's ActiveZones write reaches the zone layer, which the Modbus server then
    shows (the inactive zone's coil 0, register 4)."""
    from pymodbus.client import ModbusTcpClient

    from occpos.app.live import CameraStatus, LiveFrame
    from occpos.app.zone_live import ZoneOptions, open_zone_live
    from occpos.config import Config

    zones = tmp_path / "z.yaml"
    zones.write_text("format: occpos-zones/1\napproach_speed: 1.6\nstop_time: 0.1\nresponse_time: 0.1\n"
                     "intrusion: 0.0\nconfidence: 0.95\nrestart_delay: 0.0\nmax_age: 5.0\nzones:\n"
                     "  - {name: a, polygon: [[0, 0], [1, 0], [1, 1]], warning_margin: 0.5}\n"
                     "  - {name: b, polygon: [[5, 0], [6, 0], [6, 1]], warning_margin: 0.5}\n")
    cfg = Config()
    cfg.zones.opcua_user, cfg.zones.opcua_password = "plc", "pw"
    opc, mb = f"opc.tcp://127.0.0.1:{free_port()}", free_port()
    zl = open_zone_live(ZoneOptions(zones=zones, opcua=opc, modbus=f"127.0.0.1:{mb}"), tmp_path / "out", cfg)
    try:
        zl.update(LiveFrame(0, 0.0, None, [], [CameraStatus("cam")]))  # nobody: both clear
        client = ModbusTcpClient("127.0.0.1", port=mb)
        assert client.connect()
        assert client.read_coils(0, count=2).bits[:2] == [True, True]
        asyncio.run(_write_active(opc, ["b"], "plc", "pw"))
        assert _wait_for(lambda: zl.view.active == ("b",))
        assert client.read_coils(0, count=2).bits[:2] == [False, True]
        assert client.read_holding_registers(0, count=2).registers == [4, 3]
        client.close()
    finally:
        zl.close()
