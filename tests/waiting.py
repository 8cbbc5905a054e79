"""Waiting in tests for something another thread or process makes happen: a hang guard, never a timing check."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import TypeVar

T = TypeVar("T")


def wait_until(condition: Callable[[], object], what: str, timeout: float = 10.0, poll_s: float = 0.01) -> None:
    """Return once ``condition()`` is true; fail naming ``what`` if it is not within ``timeout`` s.

    ``timeout`` is a hang guard far above the expected wait: it only ends a test whose event never comes.
    """
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"{what}: not within {timeout} s")
        time.sleep(poll_s)


def call_within(call: Callable[[], T], what: str, timeout: float = 30.0) -> T:
    """``call()``'s result (or what it raised), failing naming ``what`` if it has not returned within ``timeout`` s.

    For a call that must give up or fail at once rather than wait (a motion's reply, a device gone):
    the call runs on a thread and ``timeout`` is a hang guard far above the expected time.
    """
    outcome: list[tuple[bool, object]] = []

    def run() -> None:
        try:
            outcome.append((True, call()))
        except BaseException as exc:  # handed to the caller, as if it had made the call itself
            outcome.append((False, exc))

    thread = threading.Thread(target=run, name=f"call-within: {what}", daemon=True)
    thread.start()
    thread.join(timeout)
    if thread.is_alive():
        raise AssertionError(f"{what}: did not return within {timeout} s")
    returned, value = outcome[0]
    if not returned:
        assert isinstance(value, BaseException)
        raise value
    return value  # type: ignore[return-value]
