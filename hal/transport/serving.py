"""Server-side machinery: queries handed from zenoh callbacks to worker threads, steady publishers.

Zenoh callbacks only enqueue (DESIGN.md pitfall): a :class:`QueryWorker`'s callback puts the query
on a queue and its own thread does the work and replies, so a slow device never blocks zenoh.
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable
from typing import Generic, TypeVar

import zenoh

from hal.transport.wire import log, refusal, send_reply

T = TypeVar("T")

_STOP = object()


class Worker(Generic[T]):
    """A thread that handles items put on its queue, one at a time, in arrival order."""

    def __init__(self, name: str, handle: Callable[[T], None],
                 on_error: Callable[[T, Exception], None] | None = None) -> None:
        self.name = name
        self._handle = handle
        self._on_error = on_error
        self._queue: queue.SimpleQueue[object] = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._loop, name=name, daemon=True)

    def enqueue(self, item: T) -> None:
        """The zenoh callback: non-blocking."""
        self._queue.put(item)

    def start(self) -> None:
        self._thread.start()

    def close(self, timeout: float = 2.0) -> None:
        """Handle what is queued, then end the thread (safe twice)."""
        if self._thread.is_alive():
            self._queue.put(_STOP)
            self._thread.join(timeout)

    def _loop(self) -> None:
        while True:
            item = self._queue.get()
            if item is _STOP:
                return
            try:
                self._handle(item)  # type: ignore[arg-type]
            except Exception as exc:
                log.exception("%s: request failed", self.name)
                if self._on_error is not None:
                    self._on_error(item, exc)  # type: ignore[arg-type]


Stamped = tuple[float, zenoh.Query]
"""A query with the time it arrived (time.monotonic()): for requests that expire while they wait."""


def stamped_query_worker(name: str, handle: Callable[[Stamped], None]) -> Worker[Stamped]:
    """A worker for stamped queries whose unexpected failures still get an error reply."""
    def on_error(item: Stamped, exc: Exception) -> None:
        send_reply(item[1], refusal(f"internal device error: {type(exc).__name__}: {exc}"))
    return Worker(name, handle, on_error)


def query_worker(name: str, handle: Callable[[zenoh.Query], None]) -> Worker[zenoh.Query]:
    """A worker for queries whose unexpected failures still get an error reply."""
    def on_error(query: zenoh.Query, exc: Exception) -> None:
        send_reply(query, refusal(f"internal device error: {type(exc).__name__}: {exc}"))
    return Worker(name, handle, on_error)


class PeriodicThread:
    """Calls ``tick()`` at a steady rate on the monotonic clock (catching up without bursts)."""

    def __init__(self, name: str, rate_hz: float, tick: Callable[[], None]) -> None:
        if not rate_hz > 0:
            raise ValueError(f"{name}: rate must be positive, got {rate_hz}")
        self.period = 1.0 / rate_hz
        self._tick = tick
        self._running = threading.Event()
        self._thread = threading.Thread(target=self._loop, name=name, daemon=True)

    def start(self) -> None:
        self._running.set()
        self._thread.start()

    def close(self) -> None:
        self._running.clear()
        if self._thread.is_alive():
            self._thread.join(max(1.0, 5 * self.period))

    def _loop(self) -> None:
        next_t = time.monotonic()
        failures = 0
        while self._running.is_set():
            try:
                self._tick()
                failures = 0
            except Exception:
                failures += 1
                if failures == 1:
                    log.exception("%s: tick failed (further failures in a row are not logged)", self._thread.name)
            next_t += self.period
            delay = next_t - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            elif delay < -self.period:
                next_t = time.monotonic()  # fell behind by more than a period: resync, no burst
