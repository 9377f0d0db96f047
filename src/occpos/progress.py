"""Progress display for long jobs: a rich progress bar on a terminal, periodic log lines otherwise."""

from __future__ import annotations

import sys
import time
from collections.abc import Iterable, Iterator
from typing import TypeVar

T = TypeVar("T")


class Progress:
    """``with Progress("tracking", total=n) as bar: bar.advance(fps=...)``.

    On a TTY a rich bar with rate and ETA (and any extra fields such as live FPS); elsewhere (CI, pipes) one
    line on stderr every ``interval`` seconds so logs stay short.
    """

    def __init__(self, description: str, total: int | None = None, unit: str = "frames",
                 interval: float = 5.0, enabled: bool = True) -> None:
        self.description, self.total, self.unit, self.interval = description, total, unit, interval
        self.enabled = enabled
        self.count = 0
        self.fields: dict[str, str] = {}
        self._rich = None
        self._task = None
        self._t0 = self._last = time.monotonic()

    def __enter__(self) -> Progress:
        if self.enabled and sys.stderr.isatty():
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                TextColumn,
                TimeElapsedColumn,
                TimeRemainingColumn,
            )
            from rich.progress import Progress as RichProgress

            self._rich = RichProgress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                                      TextColumn(f"{self.unit}"), TimeElapsedColumn(), TimeRemainingColumn(),
                                      TextColumn("{task.fields[info]}"), transient=False)
            self._rich.start()
            self._task = self._rich.add_task(self.description, total=self.total, info="")
        return self

    def advance(self, n: int = 1, **fields: object) -> None:
        self.count += n
        self.fields.update({k: str(v) for k, v in fields.items()})
        info = " ".join(f"{k}={v}" for k, v in self.fields.items())
        if self._rich is not None:
            self._rich.update(self._task, advance=n, info=info)
            return
        now = time.monotonic()
        if self.enabled and now - self._last >= self.interval:
            self._last = now
            rate = self.count / max(now - self._t0, 1e-9)
            tot = f"/{self.total}" if self.total else ""
            print(f"{self.description}: {self.count}{tot} {self.unit} ({rate:.1f}/s) {info}",
                  file=sys.stderr, flush=True)

    def __exit__(self, *exc: object) -> None:
        if self._rich is not None:
            self._rich.stop()


def track_progress(items: Iterable[T], description: str, total: int | None = None,
                   unit: str = "items") -> Iterator[T]:
    """Iterate with a progress display."""
    with Progress(description, total=total, unit=unit) as bar:
        for item in items:
            yield item
            bar.advance()
