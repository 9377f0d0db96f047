"""``--web HOST:PORT``: the address the console listens on (127.0.0.1 unless a HOST is given explicitly)."""

from __future__ import annotations

import socket
from dataclasses import dataclass

from occpos.errors import InputError, SourceError

DEFAULT_HOST = "127.0.0.1"


@dataclass(frozen=True)
class Address:
    """A listening address: ``host`` (IP literal or name), ``port`` (0 = any free port)."""

    host: str
    port: int

    def url(self, port: int | None = None) -> str:
        """``http://HOST:PORT/`` (IPv6 literals in brackets); ``port`` overrides (the one bound for port 0)."""
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port if port is None else port}/"


def parse_address(text: str, option: str = "--web") -> Address:
    """``HOST:PORT``, ``[IPv6]:PORT`` or ``:PORT`` / ``PORT`` (host 127.0.0.1) -> :class:`Address`; a malformed
    text, a port outside 0-65535 or a host that does not resolve is an :class:`InputError` naming ``option``."""
    want = f"{option}: expected HOST:PORT (e.g. 127.0.0.1:8080; 0.0.0.0:8080 to listen on every interface)"
    text = text.strip()
    host, sep, port_s = text.rpartition(":")
    if not sep:
        host, port_s = "", text
    if host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
    if not port_s.isdigit() or not 0 <= int(port_s) <= 65535:
        raise InputError(f"{want}, got {text!r}: the port must be a number 0-65535")
    host = host or DEFAULT_HOST
    try:
        socket.getaddrinfo(host, int(port_s), type=socket.SOCK_STREAM)
    except (socket.gaierror, UnicodeError) as exc:
        raise InputError(f"{want}, got {text!r}: host {host!r} does not resolve ({exc})") from None
    return Address(host, int(port_s))


def listen(addr: Address) -> socket.socket:
    """A listening socket on ``addr``; a port in use or an address not on this machine -> SourceError (exit 4)."""
    info = socket.getaddrinfo(addr.host, addr.port, type=socket.SOCK_STREAM)[0]
    sock = socket.socket(info[0], socket.SOCK_STREAM)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind(info[4])
        sock.listen(64)
    except OSError as exc:
        sock.close()
        raise SourceError(f"--web {addr.host}:{addr.port}: cannot listen ({exc.strerror or exc})") from None
    return sock


def check_free(addr: Address) -> None:
    """Fail early (SourceError, exit 4) when ``addr`` cannot be listened on, before a job creates its outputs; the
    job binds it again when it starts its console (a port taken in between is reported then, the same way)."""
    if addr.port != 0:
        listen(addr).close()
