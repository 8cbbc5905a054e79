"""Safety guards: an eternal guard that halts the running subtree within one tick.

:func:`create_safety_guard_subtree` wraps a subtree in a py_trees ``EternalGuard`` whose condition
is checked before *every* tick: when the arm reports a protective or emergency stop or a fault, or
a device has gone (not connected, liveliness lost), the child is stopped at once (a running skill's
``terminate`` cancels its motion) and the guard returns FAILURE. The reason lands in the progress
record's ``halt_reason``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Protocol

import py_trees
from py_trees.common import Access

from behaviours import world_model as wm
from hal.interfaces import Arm, Device, DeviceError
from hal.messages import NEEDS_RESET

UNSAFE_ARM_MODES = NEEDS_RESET


class HealthSource(Protocol):
    """What a guard asks each tick; both must answer without blocking."""

    def arm_problem(self) -> str | None:
        """Why the arm must not move now (unsafe mode, no state), or None."""

    def missing_devices(self) -> tuple[str, ...]:
        """Names of devices that are not present."""


class DeviceHealth:
    """A :class:`HealthSource` over HAL devices (``hal.interfaces`` Arm, Gripper, Camera: drivers or clients).

    A device is missing when it is not connected or not present (:meth:`hal.interfaces.Device.device_present`:
    a zenoh client's liveliness watch, a direct driver's connection).
    """

    def __init__(self, arm: Arm, devices: Mapping[str, Device]) -> None:
        self.arm = arm
        self.devices = dict(devices)

    def arm_problem(self) -> str | None:
        try:
            mode = self.arm.read_state().mode
        except DeviceError as exc:
            return f"arm state unavailable: {exc}"
        return f"arm in {mode}" if mode in UNSAFE_ARM_MODES else None

    def missing_devices(self) -> tuple[str, ...]:
        return tuple(name for name, device in self.devices.items()
                     if not device.is_connected or not device.device_present())


GUARD_CHECKS: tuple[str, ...] = ("arm_mode_ok", "devices_present")


class SafetyCheck:
    """The guard's condition: True while every named check passes; records the first failure."""

    def __init__(self, name: str, checks: Sequence[str]) -> None:
        unknown = [c for c in checks if c not in GUARD_CHECKS]
        if unknown or not checks:
            raise ValueError(f"guard checks {unknown or '[]'} invalid (known: {', '.join(GUARD_CHECKS)})")
        self.checks = tuple(checks)
        self.blackboard = py_trees.blackboard.Client(name=name)
        self.blackboard.register_key(key=wm.HEALTH, access=Access.READ)
        self.blackboard.register_key(key=wm.PROGRESS, access=Access.WRITE)

    def __call__(self) -> bool:
        health: HealthSource = self.blackboard.get(wm.HEALTH)
        reason = None
        if "devices_present" in self.checks and (missing := health.missing_devices()):
            reason = f"device missing: {', '.join(missing)}"
        if reason is None and "arm_mode_ok" in self.checks:
            reason = health.arm_problem()
        if reason is not None:
            progress: wm.PackProgress = self.blackboard.get(wm.PROGRESS)
            if progress.halt_reason is None:
                progress.halt_reason = f"halted by the safety guard: {reason}"
            return False
        return True


def create_safety_guard_subtree(*, name: str, child: py_trees.behaviour.Behaviour,
                                checks: Sequence[str] = GUARD_CHECKS) -> py_trees.decorators.EternalGuard:
    """``child`` guarded by the named checks before every tick (see module docstring)."""
    return py_trees.decorators.EternalGuard(name=name, child=child, condition=SafetyCheck(f"{name} check", checks))
