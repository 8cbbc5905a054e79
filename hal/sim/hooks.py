"""How the simulated devices reach the simulated world (the seam between devices and physics).

The simulated arm, gripper and camera know nothing of shoes. They report what was commanded and
executed to a :class:`WorldHooks` object, and the world (hal.sim.world.CellWorld) decides what the
motion did to the shoes by physics. :class:`EmptyWorld` is the stand-in with no shoes.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
from numpy.typing import NDArray


class WorldHooks(Protocol):
    def on_arm_motion(self, t: NDArray[np.float64], q: NDArray[np.float64]) -> float | None:
        """The arm executed joint samples ``q`` (N x 6) at times ``t`` (N, s from motion start).

        Called once per motion, when it ended: completed, or cut short by a stop (then only the
        executed part). Samples are dense enough (<= 10 ms apart) to drive contact physics. Returns
        the largest force the flange felt during the motion (N; 0.0: it touched nothing), or None
        where the world does not measure it: what the arm's state reports as ``contact_force_n``.
        """

    def on_gripper(self, closed: bool, q: NDArray[np.float64]) -> bool:
        """The gripper closed (True) or opened at arm configuration ``q``; returns whether it holds a shoe."""

    def render(self) -> tuple[NDArray[np.uint8], NDArray[np.uint16]]:
        """Colour (HxWx3 uint8 RGB) and depth (HxW uint16 mm) of the camera's view now."""

    def payload_n(self) -> float:
        """Weight (N) of what the gripper holds now, 0.0 for nothing: what the flange's force sensor adds."""


class EmptyWorld:
    """A table with nothing on it: motions do nothing, the gripper never holds, the camera sees the table."""

    def __init__(self, width: int = 640, height: int = 480, table_depth_mm: int = 900) -> None:
        self._color = np.full((height, width, 3), (120, 110, 100), dtype=np.uint8)
        self._depth = np.full((height, width), table_depth_mm, dtype=np.uint16)

    def on_arm_motion(self, t: NDArray[np.float64], q: NDArray[np.float64]) -> float | None:
        return 0.0  # nothing to touch

    def on_gripper(self, closed: bool, q: NDArray[np.float64]) -> bool:
        return False

    def payload_n(self) -> float:
        return 0.0

    def render(self) -> tuple[NDArray[np.uint8], NDArray[np.uint16]]:
        return self._color.copy(), self._depth.copy()
