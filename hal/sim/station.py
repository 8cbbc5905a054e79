"""A whole simulated station: one clock, one world, arm + gripper + camera, and serving them on zenoh.

The devices share the world hooks through a lock, because the arm (motion thread), the gripper
(command thread) and the camera (capture thread) call into the world from different threads and
the world's physics is not thread-safe.
"""

from __future__ import annotations

import math
import threading
from types import TracebackType
from typing import Self

import numpy as np
import zenoh
from numpy.typing import NDArray

from hal.robot import RobotDescription, default_robot
from hal.sim.clock import SimClock
from hal.sim.devices import SimArm, SimCamera, SimGripper
from hal.sim.hooks import EmptyWorld, WorldHooks
from hal.transport.keys import KeySpace
from hal.transport.servers import StationServers, serve_devices


class LockedHooks:
    """Serialises every call into a world (a WorldHooks itself)."""

    def __init__(self, world: WorldHooks) -> None:
        self.world = world
        self._lock = threading.RLock()

    def on_arm_motion(self, t: NDArray[np.float64], q: NDArray[np.float64]) -> float | None:
        with self._lock:
            return self.world.on_arm_motion(t, q)

    def on_gripper(self, closed: bool, q: NDArray[np.float64]) -> bool:
        with self._lock:
            return self.world.on_gripper(closed, q)

    def render(self) -> tuple[NDArray[np.uint8], NDArray[np.uint16]]:
        with self._lock:
            return self.world.render()

    def payload_n(self) -> float:
        with self._lock:
            return self.world.payload_n()


class SimStation:
    """Simulated arm, gripper and camera on one clock and one world, connected and ready.

    ``hooks`` defaults to :class:`EmptyWorld` (nothing on the table); ``time_scale`` is that of the
    :class:`SimClock` (``math.inf``: as fast as possible).
    """

    def __init__(self, hooks: WorldHooks | None = None, robot: RobotDescription | None = None,
                 time_scale: float = math.inf, *, state_rate_hz: float = 500.0) -> None:
        self.world: WorldHooks = hooks if hooks is not None else EmptyWorld()
        self.hooks = LockedHooks(self.world)
        self.robot = robot if robot is not None else default_robot()
        self.clock = SimClock(time_scale)
        self.state_rate_hz = state_rate_hz
        self.arm = SimArm(self.robot, self.hooks, self.clock)
        self.gripper = SimGripper(self.hooks, self.arm)
        self.camera = SimCamera(self.hooks, clock=self.clock)
        for device in (self.arm, self.gripper, self.camera):
            device.connect()

    def serve(self, session: zenoh.Session, keys: KeySpace) -> StationServers:
        """Start the arm, gripper and camera servers on ``session``; close the handle before the session."""
        return serve_devices(session, keys, arm=self.arm, gripper=self.gripper, camera=self.camera,
                             state_rate_hz=self.state_rate_hz)

    def close(self) -> None:
        for device in (self.camera, self.gripper, self.arm):
            device.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()
