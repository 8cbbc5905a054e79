"""`cell run --pairs N` on a terminal: one progress line after each pair, as the bench's bar tells a person how far along.

The pair's own lines (stages, steps, its verdict) scroll past; after each pair this adds where the run
stands: pairs done of N, packed and not, robot time per pair and a rough time left from the wall time
so far. Only on a terminal, and never with ``--json`` (whose stdout is one JSON object per pair).
"""

from __future__ import annotations

import time
from typing import IO, Any


class PairProgress:
    """Prints ``[k/N] ...`` to ``out`` after each pair's summary; ``enabled`` False makes it silent."""

    def __init__(self, total: int, out: IO[str], *, enabled: bool = True, clock: Any = time.monotonic) -> None:
        self.total = total
        self.out = out
        self.enabled = enabled and total > 1
        self._clock = clock
        self._started = clock()
        self._packed = self._done = 0
        self._robot_s = 0.0

    @classmethod
    def for_terminal(cls, total: int, out: IO[str], json_output: bool) -> PairProgress:
        """Enabled when ``out`` is a terminal and the run does not print JSON."""
        return cls(total, out, enabled=not json_output and out.isatty())

    def pair_ended(self, summary: dict[str, Any]) -> str | None:
        """Count the pair; the line printed (None when silent)."""
        self._done += 1
        self._packed += bool(summary["success"])
        self._robot_s += float(summary.get("robot_time_s") or 0.0)
        if not self.enabled:
            return None
        elapsed = self._clock() - self._started
        left = self.total - self._done
        line = (f"[{self._done}/{self.total}] {self._packed} packed, {self._done - self._packed} not; "
                f"robot {self._robot_s / self._done:.1f} s per pair; {_duration(elapsed)} so far")
        if left > 0:
            line += f", about {_duration(elapsed / self._done * left)} left"
        print(line, file=self.out, flush=True)
        return line


def _duration(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"
