"""The real station's devices, connected and served on the same keys as the simulated ones.

:class:`RealStation` builds the UR5e arm and the gripper on one robot link and the D415 from their
driver configs, connects them in that order (the gripper's valves are the robot's outputs) and
serves the ones asked for with :func:`hal.transport.servers.serve_devices`. A device that does not
connect closes the ones already connected and raises, so nothing is half-served.
"""

from __future__ import annotations

from collections.abc import Iterable
from types import TracebackType
from typing import Self

import zenoh

from hal.drivers.realsense import RealsenseCamera, RealsenseConfig
from hal.drivers.ur_arm import URArm
from hal.drivers.ur_config import GripperIOConfig, URArmConfig
from hal.drivers.ur_gripper import URGripper
from hal.drivers.ur_link import URLink
from hal.interfaces import Device, DeviceError
from hal.transport.keys import KeySpace
from hal.transport.servers import StationServers, serve_devices

DEVICE_NAMES = ("arm", "gripper", "camera")


class MissingDeviceConfigError(ValueError):
    """A device was asked for whose table the station config lacks."""


class RealStation:
    """The UR5e, its gripper and the D415 of one cell (any subset: bring-up serves one at a time)."""

    def __init__(self, *, arm: URArmConfig | None, gripper: GripperIOConfig | None,
                 camera: RealsenseConfig | None, devices: Iterable[str] = DEVICE_NAMES,
                 state_rate_hz: float = 500.0) -> None:
        wanted = tuple(devices)
        unknown = [d for d in wanted if d not in DEVICE_NAMES]
        if unknown:
            raise ValueError(f"unknown device {unknown[0]!r} (known: {', '.join(DEVICE_NAMES)})")
        tables = {"arm": ("arm", arm), "gripper": ("gripper", gripper), "camera": ("realsense", camera)}
        for device in wanted:
            table, config = tables[device]
            if config is None:
                raise MissingDeviceConfigError(f"the station config has no [{table}] table, which the {device} needs")
        if "gripper" in wanted and arm is None:
            raise MissingDeviceConfigError("the gripper's valves are the robot's outputs: it needs the [arm] table too")
        self.state_rate_hz = state_rate_hz
        self.link = URLink(arm) if arm is not None and ("arm" in wanted or "gripper" in wanted) else None
        self.arm = URArm(arm, self.link) if arm is not None and "arm" in wanted and self.link else None
        self.gripper = URGripper(gripper, self.link) if gripper is not None and "gripper" in wanted and self.link \
            else None
        self.camera = RealsenseCamera(camera) if camera is not None and "camera" in wanted \
            else None
        self._connected: list[Device] = []

    def connect(self) -> Self:
        """Connect every device; on the first failure close what connected and raise it."""
        try:
            if self.link is not None and not self.link.is_open:
                self.link.connect()
            for device in (self.arm, self.gripper, self.camera):
                if device is not None:
                    device.connect()
                    self._connected.append(device)
        except DeviceError:
            self.close()
            raise
        return self

    def serve(self, session: zenoh.Session, keys: KeySpace) -> StationServers:
        return serve_devices(session, keys, arm=self.arm, gripper=self.gripper, camera=self.camera,
                             state_rate_hz=self.state_rate_hz)

    @property
    def served(self) -> tuple[str, ...]:
        return tuple(name for name, d in zip(DEVICE_NAMES, (self.arm, self.gripper, self.camera), strict=True)
                     if d is not None)

    def close(self) -> None:
        for device in reversed(self._connected):
            device.close()
        self._connected.clear()
        if self.link is not None:
            self.link.close()

    def __enter__(self) -> Self:
        return self.connect()

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()
