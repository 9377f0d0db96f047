"""Overlapped stages of ``occpos track``: each stage in its own thread, joined by bounded queues.

From a SOURCE the job has three stages: the source's capture thread reads and decodes frames
(:mod:`occpos.sources`), a :class:`StageThread` runs the pose model on them, and the job's own thread runs the
camera stage (estimation + tracking) and the sinks; with ``--video`` a :class:`ThreadedSink` also draws and
encodes annotated.avi in a thread of its own. onnxruntime, OpenVINO and OpenCV release the GIL while they work, so
on a machine with cores to spare a frame costs its slowest stage instead of the sum of them.

Guarantees (the job's, kept by these classes):

* order: results come out in the order the items went in (one worker per stage, FIFO queues);
* no frame is dropped here: every queue blocks when full (a live source drops its own oldest frames before the
  pose stage, :mod:`occpos.sources.base`; files never drop);
* errors: an exception in a worker is raised in the consumer after the results before it (an
  :class:`~occpos.errors.OccposError` keeps its exit code); Ctrl-C in the job's thread, or leaving the ``with``
  block, stops the worker at its next item (``close``);
* a :class:`ThreadedSink`'s ``close`` writes every frame handed to it before closing the file, so an interrupted
  run's annotated.avi ends at the same frame as positions.csv.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

from occpos.app.sinks import JobFrame, Sink, SinkBase

T = TypeVar("T")
R = TypeVar("R")

_POLL_S = 0.2  # queue waits are timed so that a stop request (or Ctrl-C in the main thread) is seen promptly


@dataclass(frozen=True)
class _End:
    """The worker finished: normally (``error`` None) or by raising ``error``."""

    error: BaseException | None = None


def _put(q: queue.Queue, item: Any, stop: threading.Event) -> bool:
    """Put ``item``, waiting while the queue is full; False when ``stop`` was set meanwhile."""
    while not stop.is_set():
        try:
            q.put(item, timeout=_POLL_S)
            return True
        except queue.Full:
            continue
    return False


class StageThread(Generic[T, R]):
    """``fn`` applied to every item of ``items`` in a worker thread; iterate it for the results, in order.

    The worker also iterates ``items`` (e.g. a frame source's iterator), so waiting for the next input and
    computing happen outside the consumer's thread. At most ``maxsize`` results wait in the queue (the worker
    then blocks: nothing is dropped). Use as a context manager, or call :meth:`close`: it stops the worker at
    its next item, calls ``unblock`` (e.g. the frame source's ``close``, so that a worker waiting for a frame
    returns) and waits for the worker to finish the item in hand: a thread left inside onnxruntime or OpenCV
    when the interpreter exits aborts the process ('terminate called without an active exception').
    """

    def __init__(self, items: Iterable[T], fn: Callable[[T], R], maxsize: int = 2,
                 name: str = "occpos-stage", unblock: Callable[[], object] | None = None) -> None:
        if maxsize < 1:
            raise ValueError(f"maxsize: expected >= 1, got {maxsize}")
        self._items, self._fn, self._unblock = items, fn, unblock
        self._queue: queue.Queue = queue.Queue(maxsize)
        self._stop = threading.Event()
        self._done = False
        self._thread = threading.Thread(target=self._work, name=name, daemon=True)
        self._thread.start()

    def _work(self) -> None:
        end = _End()
        try:
            for item in self._items:
                if self._stop.is_set() or not _put(self._queue, self._fn(item), self._stop):
                    return
        except BaseException as exc:  # noqa: BLE001 - handed to the consumer, raised there
            end = _End(exc)
        _put(self._queue, end, self._stop)

    def __iter__(self) -> Iterator[R]:
        while not self._done:
            try:
                got = self._queue.get(timeout=_POLL_S)
            except queue.Empty:
                if not self._thread.is_alive() and self._queue.empty():  # stopped without an end marker
                    self._done = True
                continue
            if isinstance(got, _End):
                self._done = True
                if got.error is not None:
                    raise got.error
                return
            yield got

    def close(self, timeout: float | None = None) -> None:
        """Stop the worker (at its next item), unblock its input and wait for it (``timeout`` s; None = until
        it has finished the item in hand)."""
        self._stop.set()
        self._done = True
        if self._unblock is not None:
            self._unblock()
        with_items = True
        while with_items:  # unblock a worker waiting on a full queue
            try:
                self._queue.get_nowait()
            except queue.Empty:
                with_items = False
        if self._thread is not threading.current_thread():
            self._thread.join(timeout)

    def __enter__(self) -> StageThread[T, R]:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class ThreadedSink(SinkBase):
    """Runs another sink's ``write`` in a worker thread behind a bounded queue (frames in order, none dropped:
    ``write`` blocks while ``maxsize`` frames wait). An error of the inner sink is raised by the next ``write``
    or by ``close``; ``close`` writes every frame handed over, then closes the inner sink."""

    def __init__(self, inner: Sink, maxsize: int = 4) -> None:
        self.inner = inner
        self.stage = inner.stage
        self._queue: queue.Queue = queue.Queue(maxsize)
        self._error: BaseException | None = None
        self._closed = False
        self._thread = threading.Thread(target=self._work, name=f"occpos-sink-{inner.stage}", daemon=True)
        self._thread.start()

    def _work(self) -> None:
        while True:
            frame = self._queue.get()
            if frame is None:
                return
            if self._error is None:
                try:
                    self.inner.write(frame)
                except BaseException as exc:  # noqa: BLE001 - raised in the job's thread
                    self._error = exc

    def _raise(self) -> None:
        if self._error is not None:
            err, self._error = self._error, None
            raise err

    def write(self, frame: JobFrame) -> None:
        self._raise()
        self._queue.put(frame)

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._queue.put(None)
        self._thread.join()
        try:
            self._raise()
        finally:
            self.inner.close()

    def outputs(self) -> dict[str, str]:
        return self.inner.outputs()
