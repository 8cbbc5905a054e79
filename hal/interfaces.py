"""One interface per hardware family: Arm, Camera, Gripper.

Clients (zenoh, or a real driver) implement these; everything above the HAL talks only to them.
Connection misuse raises :class:`DeviceNotConnectedError` / :class:`DeviceAlreadyConnectedError`;
a command the device refuses raises :class:`CommandRefusedError` with the device's reason, so
nothing is silently dropped.
"""

from __future__ import annotations

import abc
from types import TracebackType
from typing import Self

from hal.messages import CameraInfo, GripperCommand, GripperState, JointState, JointTrajectory, RgbdFrame


class DeviceError(Exception):
    """Base of every device-level failure."""


class DeviceNotConnectedError(DeviceError, ConnectionError):
    """A method that needs a connection was called before connect() or after close()."""


class DeviceAlreadyConnectedError(DeviceError, ConnectionError):
    """connect() was called twice."""


class DeviceUnavailableError(DeviceError, ConnectionError):
    """No device answers on the key expression (its liveliness token is absent or it timed out)."""


class CommandRefusedError(DeviceError):
    """The device answered with ``ok: false``; the message is the device's reason."""


class StaleFrameError(DeviceError):
    """The newest frame is older than the maximum age asked for."""


class Device(abc.ABC):
    """Lifecycle shared by all devices: connect, close, context manager."""

    @abc.abstractmethod
    def connect(self) -> None:
        """Open the connection; raises DeviceAlreadyConnectedError if already open."""

    @abc.abstractmethod
    def close(self) -> None:
        """Release the connection; safe to call twice."""

    @property
    @abc.abstractmethod
    def is_connected(self) -> bool: ...

    def __enter__(self) -> Self:
        self.connect()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()


class Arm(Device):
    """A 6-DoF arm that executes timed joint trajectories."""

    @abc.abstractmethod
    def read_state(self) -> JointState:
        """The latest joint state."""

    @abc.abstractmethod
    def execute(self, trajectory: JointTrajectory, timeout: float | None = None) -> JointState:
        """Run a trajectory to its end and return the final state.

        Raises CommandRefusedError if the device refuses it (bad trajectory, stop, fault) and
        DeviceUnavailableError if no arm answers.
        """

    @abc.abstractmethod
    def stop(self) -> None:
        """Stop the current motion within one control cycle."""

    @abc.abstractmethod
    def reset(self) -> None:
        """Clear a protective or emergency stop or a fault, where the device allows it from software.

        What an operator's PackML reset asks of the arm. Raises CommandRefusedError with what a person
        must do first where it does not (release the emergency-stop button, a motion still running).
        """


class Gripper(Device):
    """The four-finger soft pneumatic gripper."""

    @abc.abstractmethod
    def read_state(self) -> GripperState: ...

    @abc.abstractmethod
    def command(self, command: GripperCommand, timeout: float | None = None) -> GripperState:
        """Close or open and return the state once the fingers settled."""


class Camera(Device):
    """An aligned RGB-D camera."""

    @abc.abstractmethod
    def info(self) -> CameraInfo: ...

    @abc.abstractmethod
    def read(self, timeout: float | None = None) -> RgbdFrame:
        """Capture one frame (blocking up to ``timeout``)."""
