"""The zone output options shared by ``occpos track`` and ``occpos aggregate`` (issue 14)."""

from __future__ import annotations

import typer

from occpos.commands.zones import DISCLAIMER

OPCUA = typer.Option(None, "--opcua", help="With --zones: serve the zone states on an OPC UA server at "
                     "opc.tcp://HOST:PORT (port number; docs/zones_outputs.md).")
MODBUS = typer.Option(None, "--modbus", help="With --zones: serve the zone states on a Modbus TCP server at "
                      "HOST:PORT (coil k = 1 when zone k is clear; holding register k its state code).")
ZONES_NOTE = f"With --zones: {DISCLAIMER}"
