"""The snapshot of the live zone states that the outputs (MQTT, OPC UA, Modbus, web console) publish.

A :class:`ZoneView` is immutable: the zone layer builds a new one after every frame decision and every watchdog
check, and each output thread reads the latest one it was handed, so no output ever sees a half-updated set.

State codes (Modbus holding registers, OPC UA ``StateCode``); 0 is fault so that a register nobody wrote, a
zeroed PLC input or a lost connection read as the protective state:

====  ============  =====================================================================
code  state         meaning
====  ============  =====================================================================
0     fault         no valid decision (stale data, latency over budget, blind band, backend failed, stopped)
1     protective    somebody within S (or the restart interlock holds)
2     warning       somebody within S + warning_margin
3     clear         nobody within S + warning_margin
4     inactive      not in the active zone set (still decided and logged; outputs show inactive)
====  ============  =====================================================================
"""

from __future__ import annotations

import math
from dataclasses import dataclass

INACTIVE = "inactive"
STATE_CODES = {"fault": 0, "protective": 1, "warning": 2, "clear": 3, INACTIVE: 4}


@dataclass(frozen=True)
class ZoneStatus:
    """One zone as the outputs show it: ``state`` (with 'inactive'), its ``code``, ``min_margin`` m (NaN with
    nobody), the ``track_id`` reaching it (-1), the last event's ``reason`` and the frame decided on."""

    name: str
    state: str
    min_margin: float
    track_id: int
    reason: str
    frame: int | None

    @property
    def code(self) -> int:
        return STATE_CODES[self.state]

    @property
    def clear(self) -> bool:
        """The only state in which a machine may run unrestricted (a Modbus coil is 1 only then)."""
        return self.state == "clear"

    def record(self, seq: int, time: float) -> dict:
        """The MQTT state message of this zone (``min_margin`` null with nobody)."""
        margin = self.min_margin if math.isfinite(self.min_margin) else None
        return {"format": "occpos-zone-state/1", "zone": self.name, "state": self.state, "code": self.code,
                "min_margin": margin, "track_id": self.track_id if margin is not None else None,
                "reason": self.reason, "frame": self.frame, "time": time, "seq": seq}


@dataclass(frozen=True)
class ZoneView:
    """Every zone at one instant: ``seq`` counts the views (frames and watchdog checks: a PLC heartbeat),
    ``time`` wall clock s (epoch) of the decision, ``separation`` S m in use, ``active`` the active zone names."""

    seq: int
    time: float
    zones: tuple[ZoneStatus, ...]
    separation: float
    active: tuple[str, ...]


def initial_view(names: list[str], separation: float, time: float) -> ZoneView:
    """Before the first frame: every zone in fault (no data yet)."""
    return ZoneView(0, time, tuple(ZoneStatus(n, "fault", float("nan"), -1, "no data yet", None) for n in names),
                    separation, tuple(names))
