"""Waiting in tests for something another thread or process makes happen: a hang guard, never a timing check."""

from __future__ import annotations

import time
from collections.abc import Callable


def wait_until(condition: Callable[[], object], what: str, timeout: float = 10.0, poll_s: float = 0.01) -> None:
    """Return once ``condition()`` is true; fail naming ``what`` if it is not within ``timeout`` s.

    ``timeout`` is a hang guard far above the expected wait: it only ends a test whose event never comes.
    """
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"{what}: not within {timeout} s")
        time.sleep(poll_s)
