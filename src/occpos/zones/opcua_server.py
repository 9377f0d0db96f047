"""OPC UA server of the live zone states (asyncua, in its own thread and event loop).

Address space (namespace ``urn:occpos:zones``, string node ids so a PLC configuration can name them)::

    Objects/Zones                         object
      ActiveZones   zones.ActiveZones     String[]  the active zone set (writable by zones.opcua_user only)
      Separation    zones.Separation      Double    S in use, m
      <NAME>                              object, one per zone
        State             zones.<NAME>.State             String  fault | protective | warning | clear | inactive
        StateCode         zones.<NAME>.StateCode         Int32   0 fault, 1 protective, 2 warning, 3 clear,
                                                                 4 inactive (occpos.zones.view)
        Margin            zones.<NAME>.Margin            Double  min over people of d - Z - S, m (NaN: nobody)
        HeartbeatCounter  zones.<NAME>.HeartbeatCounter  UInt32  the view counter: grows with every frame and
                                                                 every watchdog check (max_age / 2)
        LastUpdate        zones.<NAME>.LastUpdate        DateTime  wall clock of the decision (UTC)
        Reason            zones.<NAME>.Reason            String  why the zone is in its state

**Access.** Anonymous clients may browse, read and subscribe when ``zones.opcua_anonymous_read`` (default) and
never write; ``zones.opcua_user`` / ``zones.opcua_password`` (or ``OCCPOS_OPCUA_PASSWORD``) may also write
ActiveZones; nobody can change the address space. Without a user ActiveZones is read-only. The endpoint offers
security policy None only: the user name and password then cross the network unencrypted, so keep the server on
a machine network the integrator controls (docs/zones_outputs.md). A written ActiveZones that is not a list of
distinct zone names is refused: the node is set back and a warning logged.
"""

from __future__ import annotations

import asyncio
import hmac
import logging
import math
import os
import threading
from collections.abc import Callable
from datetime import datetime, timezone
from typing import Any

from occpos.config import ZonesConfig
from occpos.errors import InputError
from occpos.zones.serve_thread import LoopThread, check_free, parse_opcua
from occpos.zones.view import ZoneView

log = logging.getLogger("occpos.zones")

NAMESPACE = "urn:occpos:zones"
POLL_S = 0.02  # s between two looks at the latest view / the ActiveZones node


def _rules() -> Any:
    """The permission rules: users read and write, anonymous read only, nobody edits the address space."""
    from asyncua import ua
    from asyncua.crypto.permission_rules import USER_TYPES, PermissionRuleset, UserRole

    node_id: Any = ua.NodeId  # asyncua annotates its ids as its own Int32 type; they are plain ints
    full = {node_id(t) for t in USER_TYPES}
    read = full - {node_id(ua.ObjectIds.WriteRequest_Encoding_DefaultBinary),
                   node_id(ua.ObjectIds.CallRequest_Encoding_DefaultBinary)}

    class Rules(PermissionRuleset):
        allowed = {UserRole.Admin: full, UserRole.User: full, UserRole.Anonymous: read}

        def check_validity(self, user: Any, action_type_id: Any, body: Any) -> bool:
            return action_type_id in self.allowed.get(user.role, set())

    return Rules()


class _Users:
    """asyncua user manager: the configured user (constant-time comparison) or, if allowed, anonymous."""

    def __init__(self, user: str, password: str, anonymous: bool) -> None:
        self.user, self.password, self.anonymous = user, password, anonymous

    def get_user(self, iserver: Any, username: str | None = None, password: str | None = None,
                 certificate: Any = None) -> Any:
        from asyncua.crypto.permission_rules import User, UserRole

        if username is not None or password is not None:
            ok = bool(self.user) and hmac.compare_digest(str(username or "").encode(), self.user.encode()) \
                and hmac.compare_digest(str(password or "").encode(), self.password.encode())
            return User(role=UserRole.User, name=username) if ok else None
        # anonymous (X509 identity tokens are not offered, so ``certificate`` is only the channel's)
        return User(role=UserRole.Anonymous) if self.anonymous else None


class OpcUaZones:
    """Serves the zone views on ``endpoint`` (``opc.tcp://HOST:PORT``) until :meth:`close`. ``on_active`` is
    called (from the server's thread) with a valid written ActiveZones list."""

    def __init__(self, endpoint: str, names: list[str], cfg: ZonesConfig,
                 on_active: Callable[[list[str]], None] | None = None) -> None:
        self.host, self.port = parse_opcua(endpoint)
        self.endpoint = endpoint
        self.names = list(names)
        self.user = cfg.opcua_user
        self.password = cfg.opcua_password or os.environ.get("OCCPOS_OPCUA_PASSWORD", "")
        if self.user and not self.password:
            raise InputError("zones.opcua_password: expected a password for zones.opcua_user "
                             f"{self.user!r} (or OCCPOS_OPCUA_PASSWORD)")
        if not self.user and not cfg.opcua_anonymous_read:
            raise InputError("zones.opcua_anonymous_read: false with no zones.opcua_user: nobody could connect")
        self.anonymous = bool(cfg.opcua_anonymous_read)
        self.on_active = on_active
        self._shown = list(self.names)  # the ActiveZones value occpos stands behind
        self._view: ZoneView | None = None
        self._lock = threading.Lock()
        self._stopping: asyncio.Event | None = None
        check_free(self.host, self.port, f"--opcua {endpoint}")  # fail fast: asyncua takes seconds to init
        self._thread = LoopThread("occpos-opcua")
        self._thread.start(self._main, f"--opcua {endpoint}")

    def update(self, view: ZoneView, events: list[dict]) -> None:
        with self._lock:
            self._view = view

    async def _main(self, ready: Callable[[], None]) -> None:
        from asyncua import Server, ua

        for name in ("asyncua", "asyncua.server.server"):  # its start-up failure is reported by LoopThread
            logging.getLogger(name).setLevel(logging.CRITICAL)
        self._stopping = asyncio.Event()
        server = Server(user_manager=_Users(self.user, self.password, self.anonymous))  # type: ignore[arg-type]
        await server.init()
        server.set_endpoint(f"opc.tcp://{self.host}:{self.port}/")
        server.set_server_name("occpos zones")
        server.set_security_policy([ua.SecurityPolicyType.NoSecurity], permission_ruleset=_rules())
        server.set_identity_tokens(([ua.AnonymousIdentityToken] if self.anonymous else [])
                                   + ([ua.UserNameIdentityToken] if self.user else []))
        nodes = await self._build(server, await server.register_namespace(NAMESPACE))
        await server.start()
        ready()
        try:
            seq = -1
            while not self._stopping.is_set():
                seq = await self._apply(nodes, seq)
                try:
                    await asyncio.wait_for(self._stopping.wait(), POLL_S)
                except asyncio.TimeoutError:
                    pass
        finally:
            await server.stop()

    async def _build(self, server: Any, idx: int) -> dict[str, Any]:
        """The address space of the module docstring -> {'zones.<NAME>.<Var>' | 'zones.ActiveZones' ...: node}."""
        from asyncua import ua

        root = await server.get_objects_node().add_object(f"ns={idx};s=zones", "Zones")
        nodes = {"zones.ActiveZones": await root.add_variable(f"ns={idx};s=zones.ActiveZones", "ActiveZones",
                                                              list(self.names), ua.VariantType.String),
                 "zones.Separation": await root.add_variable(f"ns={idx};s=zones.Separation", "Separation",
                                                             math.nan, ua.VariantType.Double)}
        if self.user:
            await nodes["zones.ActiveZones"].set_writable(True)
        init = {"State": ("fault", ua.VariantType.String), "StateCode": (0, ua.VariantType.Int32),
                "Margin": (math.nan, ua.VariantType.Double), "HeartbeatCounter": (0, ua.VariantType.UInt32),
                "LastUpdate": (datetime.now(timezone.utc), ua.VariantType.DateTime),
                "Reason": ("no data yet", ua.VariantType.String)}
        for name in self.names:
            obj = await root.add_object(f"ns={idx};s=zones.{name}", name)
            for var, (value, vt) in init.items():
                key = f"zones.{name}.{var}"
                nodes[key] = await obj.add_variable(f"ns={idx};s={key}", var, value, vt)
        return nodes

    async def _apply(self, nodes: dict[str, Any], seq: int) -> int:
        """Write the latest view into the nodes (when new) and act on a written ActiveZones; returns its seq."""
        from asyncua import ua

        with self._lock:
            view = self._view
        if view is not None and view.seq != seq:
            stamp = datetime.fromtimestamp(view.time, timezone.utc)
            for z in view.zones:
                k = f"zones.{z.name}."
                await nodes[k + "State"].write_value(z.state, ua.VariantType.String)
                await nodes[k + "StateCode"].write_value(z.code, ua.VariantType.Int32)
                await nodes[k + "Margin"].write_value(float(z.min_margin), ua.VariantType.Double)
                await nodes[k + "HeartbeatCounter"].write_value(view.seq % 2**32, ua.VariantType.UInt32)
                await nodes[k + "LastUpdate"].write_value(stamp, ua.VariantType.DateTime)
                await nodes[k + "Reason"].write_value(z.reason, ua.VariantType.String)
            await nodes["zones.Separation"].write_value(view.separation, ua.VariantType.Double)
        await self._active(nodes["zones.ActiveZones"], view)
        return view.seq if view is not None else seq

    async def _active(self, node: Any, view: ZoneView | None) -> None:
        """Keep ActiveZones equal to the view's active set; a client's write in between is handed to
        ``on_active`` when valid, else set back (network input)."""
        from asyncua import ua

        current = list(view.active) if view is not None else list(self.names)
        if current != self._shown:  # changed by occpos (web console, this server): show it
            await node.write_value(current, ua.VariantType.String)
            self._shown = current
            return
        value = await node.read_value()
        if value == self._shown:
            return
        ok = (isinstance(value, list) and all(isinstance(v, str) for v in value) and len(set(value)) == len(value)
              and set(value) <= set(self.names))
        if ok and self.on_active is not None:
            try:
                self.on_active(list(value))
                self._shown = list(value)
                return
            except InputError as exc:
                log.warning("OPC UA ActiveZones: %s", exc)
        else:
            log.warning("OPC UA ActiveZones: refused %.80r (expected distinct names among %s)", value,
                        ", ".join(self.names))
        await node.write_value(self._shown, ua.VariantType.String)

    def close(self) -> None:
        async def shutdown() -> None:
            if self._stopping is not None:
                self._stopping.set()

        self._thread.stop(shutdown)
