"""A server (OPC UA, Modbus) in its own thread and asyncio event loop, and the endpoint options' parsers.

:class:`LoopThread` starts a coroutine in a new thread and waits until it says it is serving (or failed): a port
in use becomes a :class:`SourceError` (exit 4, one line) in the caller's thread, not a traceback in a thread.
"""

from __future__ import annotations

import asyncio
import socket
import threading
from collections.abc import Callable, Coroutine
from typing import Any
from urllib.parse import urlsplit

from occpos.errors import InputError, SourceError

START_TIMEOUT = 20.0  # s a server may take to start listening (asyncua builds its address space first)


def parse_hostport(text: str, what: str) -> tuple[str, int]:
    """``HOST:PORT`` (``[::1]:PORT`` for IPv6) -> (host, port); InputError naming ``what`` (e.g. '--modbus')."""
    host, sep, port = str(text).rpartition(":")
    host = host.strip("[]")
    if not sep or not host or not port.isdigit() or not 1 <= int(port) <= 65535:
        raise InputError(f"{what}: expected HOST:PORT with a port in 1..65535, got {text!r}")
    return host, int(port)


def parse_opcua(url: str, what: str = "--opcua") -> tuple[str, int]:
    """``opc.tcp://HOST:PORT[/path]`` -> (host, port); InputError naming ``what``."""
    parts: Any = None
    try:
        parts = urlsplit(str(url))
        port = parts.port
    except ValueError:
        port = None
        parts = None
    if parts is None or parts.scheme != "opc.tcp" or not parts.hostname or port is None or not 1 <= port <= 65535:
        raise InputError(f"{what}: expected opc.tcp://HOST:PORT with a port in 1..65535, got {url!r}")
    return parts.hostname, port


def check_free(host: str, port: int, what: str) -> None:
    """SourceError (exit 4, one line) when ``host:port`` cannot be bound now (in use, or not this machine's)."""
    try:
        with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as s:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            s.bind((host, port))
    except OSError as exc:
        raise SourceError(f"{what}: cannot serve ({exc.strerror or exc})") from None


class LoopThread:
    """``LoopThread(name).start(main)``: run ``main(ready)`` in a new event loop thread; ``main`` calls
    ``ready()`` once it serves. :meth:`start` returns then, or raises :class:`SourceError` with ``what`` and the
    error when ``main`` failed first. :meth:`call` schedules a coroutine from another thread; :meth:`stop`
    runs ``shutdown`` in the loop and joins the thread."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.loop = asyncio.new_event_loop()
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._main: Callable[[Callable[[], None]], Coroutine[Any, Any, None]] | None = None

    def _run(self) -> None:
        asyncio.set_event_loop(self.loop)
        try:
            assert self._main is not None
            self.loop.run_until_complete(self._main(self._ready.set))
        except BaseException as exc:  # noqa: BLE001 - handed to the starting thread
            self._error = exc
        finally:
            self._ready.set()
            self.loop.run_until_complete(self.loop.shutdown_asyncgens())
            self.loop.close()

    def start(self, main: Callable[[Callable[[], None]], Coroutine[Any, Any, None]], what: str) -> None:
        self._main = main
        self._thread.start()
        if not self._ready.wait(START_TIMEOUT):
            raise SourceError(f"{what}: the server did not start within {START_TIMEOUT:g} s")
        if self._error is not None or not self._thread.is_alive():
            why = self._error
            raise SourceError(f"{what}: cannot serve ({type(why).__name__}: {why})" if why else
                              f"{what}: the server stopped at once")

    @property
    def running(self) -> bool:
        return self._thread.is_alive()

    def stop(self, shutdown: Callable[[], Coroutine[Any, Any, None]], timeout: float = 10.0) -> None:
        """Run ``shutdown()`` in the loop (which ends ``main``) and join the thread."""
        if not self._thread.is_alive():
            return
        fut = asyncio.run_coroutine_threadsafe(shutdown(), self.loop)
        try:
            fut.result(timeout)
        except Exception:  # noqa: BLE001 - a failing shutdown must not keep the job from exiting
            pass
        self._thread.join(timeout)
