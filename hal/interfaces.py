"""One interface per hardware family: Arm, Camera, Gripper; and the two sides of an arm's supervision.

Clients (zenoh, or a real driver) implement these; everything above the HAL talks only to them.
:class:`SupervisedArm` is what the cell runtime asks of the arm it commands (a state sampled after a
given moment, whether a motion is under way, why the arm cut the last one short);
:class:`WatchdogArm` is what an arm server asks of the device behind it (the controller's heartbeat,
how the last motion ended). Both are declared here so a capability is found by type, never probed.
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

    def device_present(self) -> bool:
        """Whether the device is there now, without a round trip: what a safety guard asks every tick.

        A driver that talks to its device directly is there while connected; a client that watches
        its device's liveliness (hal.transport) says whether the token is seen.
        """
        return self.is_connected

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


ARM_STOP_CAUSES = frozenset({"protective_stop", "emergency_stop", "fault", "watchdog"})
"""How an arm may cut a motion short by itself (not a requested stop, not a refusal)."""


class SupervisedArm(Arm):
    """An arm as the cell runtime supervises it (hal.transport.clients.ZenohArm, hal.sim.devices.SimArm).

    Before it decides on the arm's state after an operator's action the runtime reads a state
    sampled after that moment; before it names why a pair halted it waits for the motion under way
    to reply, and reports what the arm said of it.
    """

    @abc.abstractmethod
    def read_state_since(self, wall_s: float, timeout: float | None = None) -> JointState:
        """A state sampled at or after ``wall_s`` (``time.time()``), waiting up to ``timeout`` for it.

        An arm read directly is always current and returns :meth:`read_state`; a streamed state may
        lag. Raises DeviceUnavailableError when no such sample comes in time.
        """

    @property
    @abc.abstractmethod
    def is_executing(self) -> bool:
        """An ``execute`` is under way: its answer (how the motion ended) is still to come."""

    @property
    @abc.abstractmethod
    def last_stop_detail(self) -> str | None:
        """What the arm said when it cut the last motion short by itself (ARM_STOP_CAUSES), for a person;
        None when it completed, was stopped on request or was refused."""


class WatchdogArm(Arm):
    """The arm behind an arm server (hal.transport.servers.ArmServer): it watches the controller's heartbeat.

    A robot controller stops its arm when the host that commands it goes silent; the server feeds it
    each heartbeat and reports a motion the watchdog cut short as such.
    """

    @abc.abstractmethod
    def heartbeat(self) -> None:
        """The controller is alive: restart the watchdog's count (an arm without a watchdog ignores it)."""

    @property
    @abc.abstractmethod
    def last_stop_cause(self) -> str | None:
        """How the arm cut its last motion short by itself (one of ARM_STOP_CAUSES), None if it did not."""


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
