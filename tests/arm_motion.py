"""The arm as the tests watch it over zenoh: every ``arm/state`` sample with when it arrived, and motions counted.

Shared by the tests that check an operator's command halts the arm (``cell command``, the HMI's buttons):
they subscribe an :class:`ArmRecorder` to ``arm/state`` of the devices process, and stop the controller
process they started with :func:`stop_controller`.
"""

from __future__ import annotations

import json
import signal
import subprocess
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import zenoh

from tests.waiting import wait_until

STILL = 1e-6
"""The largest joint speed (rad/s) that counts as not moving."""
WAIT_S = 60.0
"""Hang guard for the arm to start a motion (a pair takes ~8 s here)."""


@dataclass
class ArmSample:
    received: float  # time.monotonic() in this process
    q: tuple[float, ...]
    speed: float
    mode: str


@dataclass
class ArmRecorder:
    """Every arm/state sample, with when it arrived; the zenoh callback only appends."""

    samples: list[ArmSample] = field(default_factory=list)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def __call__(self, sample: zenoh.Sample) -> None:
        s = json.loads(sample.payload.to_bytes())
        entry = ArmSample(time.monotonic(), tuple(s["q"]), max(abs(v) for v in s["qd"]), s["mode"])
        with self.lock:
            self.samples.append(entry)

    def since(self, t: float) -> list[ArmSample]:
        with self.lock:
            return [s for s in self.samples if s.received >= t]

    def motions_started(self, since: float) -> int:
        """How many times the arm went from still to moving after ``since``."""
        count, moving = 0, False
        for s in self.since(since):
            now = s.mode == "moving" and s.speed > STILL
            count += now and not moving
            moving = now
        return count

    def wait_until(self, predicate: Callable[[], bool], what: str, timeout: float = WAIT_S) -> None:
        wait_until(predicate, what, timeout=timeout, poll_s=0.002)



def stop_controller(process: subprocess.Popen[str]) -> int:
    """SIGTERM (the controller stops the cell and exits), SIGKILL if it does not within the guard."""
    if process.poll() is None:
        process.send_signal(signal.SIGTERM)
        try:
            process.wait(timeout=30)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(timeout=10)
    if process.stdout is not None:
        process.stdout.close()
    return int(process.returncode)
