"""Wakes the console's pushers (WebSocket and video clients) from the job thread, without a queue.

Each client loops: take :attr:`Hub.event`, read the newest snapshot, send it, ``await`` the event. The job thread
calls :meth:`Hub.notify` per frame, which replaces the event on the server's loop (``call_soon_threadsafe``) and
sets the old one: a client busy sending while several frames pass wakes once and reads the newest state (a slow
client skips states; nothing piles up). :meth:`close` wakes everyone for good.
"""

from __future__ import annotations

import asyncio
import threading


class Hub:
    """The loop-side wake-up events and the count of connected streaming clients."""

    def __init__(self, max_clients: int) -> None:
        self.max_clients = max_clients
        self.loop: asyncio.AbstractEventLoop | None = None
        self.event = asyncio.Event()
        self.closed = threading.Event()
        self.clients = 0

    def bind(self, loop: asyncio.AbstractEventLoop) -> None:
        """Called on the server's loop at start-up."""
        self.loop = loop
        self.event = asyncio.Event()

    def _wake(self) -> None:
        old, self.event = self.event, asyncio.Event()
        old.set()

    def notify(self) -> None:
        """From any thread: wake every waiting client (a no-op before start-up and after the loop stopped)."""
        loop = self.loop
        if loop is None:
            return
        try:
            loop.call_soon_threadsafe(self._wake)
        except RuntimeError:  # the loop has closed (the console is stopping)
            pass

    def close(self) -> None:
        """Stop every stream (they end after their current send)."""
        self.closed.set()
        self.notify()

    def admit(self) -> bool:
        """On the loop: count one more streaming client, False when ``max_clients`` are connected."""
        if self.clients >= self.max_clients:
            return False
        self.clients += 1
        return True

    def leave(self) -> None:
        self.clients -= 1
