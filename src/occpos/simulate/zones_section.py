"""The optional ``zones:`` section of a scene: inline ``occpos-zones/1`` content or a path to a zone file.

The simulator keeps the section opaque (simulate may not import the zone layer, which sits beside it): it only
resolves a path (relative to the scene file) and reads the YAML. The application layer
(:mod:`occpos.app.simulate_job`) checks it with :func:`occpos.zones.spec.parse_zones` and writes it next to
truth.csv as ``zones.yaml``, so that ``occpos evaluate --truth truth.csv --zones zones.yaml`` finds it.

occpos is a monitoring and assistance layer, not a safety-rated device (no PL/SIL); simulated zone results are
no validation of a safety function.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from occpos.errors import InputError

ZONES_FILE = "zones.yaml"   # the section as written next to truth.csv


@dataclass(frozen=True)
class ZonesSection:
    """The section's mapping (unchecked) and ``source``: the file its relative paths (moving: {file}) and its
    error messages refer to (the zone file, or the scene file for inline content)."""

    data: dict[str, Any]
    source: Path


def zones_section(value: Any, scene_file: Path | None, base: Path) -> ZonesSection:
    """The scene's ``zones`` value -> :class:`ZonesSection`; a path is read (relative to ``base``)."""
    where = f"{scene_file or '<scene>'}: zones"
    if isinstance(value, str):
        from occpos.yamlio import read_yaml

        path = Path(value) if Path(value).is_absolute() else base / value
        data = read_yaml(path, what="zone file")
        source = path
    elif isinstance(value, dict):
        data, source = value, scene_file or base / "<scene>"
    else:
        raise InputError(f"{where}: expected an occpos-zones/1 mapping or the path of a zone file, got "
                         f"{type(value).__name__}")
    if not isinstance(data, dict):
        raise InputError(f"{source}: expected an occpos-zones/1 mapping, got {type(data).__name__}")
    return ZonesSection(dict(data), source)
