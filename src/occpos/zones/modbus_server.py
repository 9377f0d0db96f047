"""Modbus TCP server of the live zone states (pymodbus, in its own thread and event loop); read-only.

Data model (device id: any; addresses 0-based, zone k = the k-th zone of the zone file):

* **coil k** (function 1): 1 when zone k is **clear**, 0 otherwise (warning, protective, fault, inactive; also
  before the first frame and after the end): a PLC reading 0 must restrict the machine.
* **holding register k** (function 3): zone k's state code, 0 fault, 1 protective, 2 warning, 3 clear,
  4 inactive (:mod:`occpos.zones.view`; 0 = fault so that a zeroed register reads as the protective state).
* **holding register N** (N = number of zones): heartbeat, the view counter modulo 65536; it grows with every
  frame and every watchdog check (max_age / 2), so a PLC that sees it stop must treat every zone as fault.

Writes (functions 5, 6, 15, 16) are refused with exception code 1 (illegal function): the zone states are
occpos' output only.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

from occpos.zones.serve_thread import LoopThread, parse_hostport
from occpos.zones.view import ZoneView

READ_COILS, READ_HOLDING = 1, 3


def coil_words(clear: list[bool], n_words: int) -> list[int]:
    """Coils packed 16 to a register, coil k = bit k % 16 of word k // 16 (pymodbus' bit block layout)."""
    words = [0] * n_words
    for k, on in enumerate(clear):  # a few zones: once per read request
        if on and k // 16 < n_words:
            words[k // 16] |= 1 << (k % 16)
    return words


class ModbusZones:
    """Serves the zone views on ``address`` (``HOST:PORT``) until :meth:`close`; values are taken from the latest
    view at each request."""

    def __init__(self, address: str, names: list[str]) -> None:
        self.host, self.port = parse_hostport(address, "--modbus")
        self.names = list(names)
        self._view: ZoneView | None = None
        self._lock = threading.Lock()
        self._server: Any = None
        self._thread = LoopThread("occpos-modbus")
        self._thread.start(self._main, f"--modbus {address}")

    def update(self, view: ZoneView, events: list[dict]) -> None:
        with self._lock:
            self._view = view

    def values(self) -> tuple[list[bool], list[int]]:
        """(coils, holding registers) of the latest view (every zone fault before the first)."""
        with self._lock:
            view = self._view
        if view is None:
            return [False] * len(self.names), [0] * len(self.names) + [0]
        return [z.clear for z in view.zones], [z.code for z in view.zones] + [view.seq % 65536]

    async def _action(self, function_code: int, start_address: int, address: int, count: int,
                      current_registers: list[int], set_values: list[int] | list[bool] | None) -> Any:
        from pymodbus.constants import ExcCodes

        if set_values is not None:
            return ExcCodes.ILLEGAL_FUNCTION
        coils, holding = self.values()
        if function_code == READ_COILS:
            current_registers[:] = coil_words(coils, len(current_registers))
        elif function_code == READ_HOLDING:
            current_registers[:len(holding)] = holding[:len(current_registers)]
        return None

    def _device(self) -> Any:
        from pymodbus.simulator import DataType, SimData, SimDevice

        n = len(self.names)
        bits = [SimData(0, values=[False] * n, datatype=DataType.BITS)]
        unused = [SimData(0, values=[False], datatype=DataType.BITS)]
        regs = [SimData(0, values=[0] * (n + 1), datatype=DataType.REGISTERS)]
        inputs = [SimData(0, values=[0], datatype=DataType.REGISTERS)]
        return SimDevice(0, simdata=(bits, unused, regs, inputs), action=self._action)

    async def _main(self, ready: Callable[[], None]) -> None:
        import logging

        from pymodbus.server import ModbusTcpServer

        logging.getLogger("pymodbus").setLevel(logging.ERROR)
        self._server = ModbusTcpServer(self._device(), address=(self.host, self.port))
        await self._server.serve_forever(background=True)  # raises when the port cannot be bound
        ready()
        await self._server.serving

    def close(self) -> None:
        async def shutdown() -> None:
            if self._server is not None:
                await self._server.shutdown()

        self._thread.stop(shutdown)
