"""Small statistics for benchmark reports: Wilson score intervals, means and percentiles."""

from __future__ import annotations

import math
from collections.abc import Sequence

Z_95 = 1.959963984540054


def wilson_interval(successes: int, trials: int, z: float = Z_95) -> tuple[float, float]:
    """Wilson score interval for a binomial proportion (default 95 %).

    Unlike the normal approximation it stays inside [0, 1] and is honest at 0/n and n/n, which is
    where a 99 % goal lives.
    """
    if trials <= 0:
        raise ValueError(f"trials must be positive, got {trials}")
    if not 0 <= successes <= trials:
        raise ValueError(f"successes must lie in 0..{trials}, got {successes}")
    p = successes / trials
    z2 = z * z
    centre = (p + z2 / (2 * trials)) / (1 + z2 / trials)
    half = z * math.sqrt(p * (1 - p) / trials + z2 / (4 * trials * trials)) / (1 + z2 / trials)
    return max(0.0, centre - half), min(1.0, centre + half)


def goal_verdict(successes: int, trials: int, goal: float) -> str:
    """What ``successes`` of ``trials`` show about a success-rate goal, at 95 %: ``met`` only when the
    Wilson lower bound reaches it, ``not met`` when the upper bound stays below it, else
    ``not shown at n = trials`` (too few trials to tell: 2/2 is 34-100 %)."""
    lo, hi = wilson_interval(successes, trials)
    if lo >= goal:
        return "met"
    if hi < goal:
        return "not met"
    return f"not shown at n = {trials}"


def mean(values: Sequence[float]) -> float:
    return sum(values) / len(values) if values else float("nan")


def percentile(values: Sequence[float], q: float) -> float:
    """Linear-interpolated percentile, q in 0..100."""
    if not values:
        return float("nan")
    ordered = sorted(values)
    pos = (len(ordered) - 1) * q / 100.0
    lo, hi = math.floor(pos), math.ceil(pos)
    return ordered[lo] + (ordered[hi] - ordered[lo]) * (pos - lo)
