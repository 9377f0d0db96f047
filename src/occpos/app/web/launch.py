"""Starting the console for a job: ``open_console(--web text, cfg.web, cameras, zones)``."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

from occpos.app.web.address import parse_address
from occpos.app.web.consumer import WebConsumer
from occpos.app.web.server import WebServer
from occpos.camera.model import Camera
from occpos.config import WebConfig
from occpos.errors import InputError

MIN_TOKEN = 16  # characters: ~95 bits from a random printable-ASCII token (e.g. `openssl rand -hex 16`: 32)


def load_token(path: str) -> str | None:
    """The write token in ``web.token_file`` (surrounding whitespace stripped), None when no file is configured;
    an unreadable file or a token shorter than :data:`MIN_TOKEN` printable ASCII characters is an InputError."""
    if not path:
        return None
    try:
        text = Path(path).read_text(encoding="utf-8").strip()
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: web.token_file: cannot read the token ({exc})") from None
    if len(text) < MIN_TOKEN or not all(33 <= ord(ch) < 127 for ch in text):
        raise InputError(f"{path}: web.token_file: expected a token of at least {MIN_TOKEN} printable ASCII "
                         f"characters without spaces, got {len(text)} characters")
    return text


def open_console(spec: str, cfg: WebConfig, cameras: list[Camera], zones: Any = None,
                 broker: str = "none") -> WebConsumer:
    """Parse ``--web``, read the token, start the server (its URL printed on stderr); the caller closes the
    returned consumer. Port in use -> SourceError (exit 4); a malformed address -> InputError."""
    addr = parse_address(spec)
    token = load_token(cfg.token_file)
    console = WebConsumer(cfg, cameras, zones=zones, broker=broker, token=token)
    server = WebServer(console, addr)
    console.server = server
    server.start()
    console.url = server.url
    mode = "writes need the token of web.token_file" if token else "read-only"
    print(f"occpos: web console at {server.url} ({mode})", file=sys.stderr, flush=True)
    return console
