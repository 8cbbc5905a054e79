"""Shared pieces of the hal tests: a recording world and straight joint-space trajectories.

Imported only by ``tests/hal/conftest.py``, which hands them to the tests as fixtures.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from hal.messages import JointTrajectory
from hal.sim.hooks import EmptyWorld


class RecordingWorld(EmptyWorld):
    """An empty table that remembers every motion and gripper call it was told about."""

    def __init__(self) -> None:
        super().__init__()
        self.motions: list[tuple[NDArray[np.float64], NDArray[np.float64]]] = []
        self.gripper_calls: list[tuple[bool, NDArray[np.float64]]] = []

    def on_arm_motion(self, t: NDArray[np.float64], q: NDArray[np.float64]) -> float | None:
        self.motions.append((t.copy(), q.copy()))
        return None  # measures no force

    def on_gripper(self, closed: bool, q: NDArray[np.float64]) -> bool:
        self.gripper_calls.append((closed, q.copy()))
        return closed


def ramp(q0: Sequence[float], delta: Sequence[float], duration: float, n: int = 21) -> JointTrajectory:
    """A straight joint-space move from ``q0`` by ``delta`` over ``duration`` s, ``n`` points."""
    t = np.linspace(0.0, duration, n)
    q = np.asarray(q0, dtype=float) + np.outer(t / duration, np.asarray(delta, dtype=float))
    return JointTrajectory.from_arrays(t, q)
