"""The soft pneumatic gripper behind :class:`hal.interfaces.Gripper`: its valves on the UR's outputs.

The fingers inflate when the close valve opens and vent through the open valve (if one is wired);
which output is which, and the supply regulator's analog output, are station config
(:class:`hal.drivers.ur_config.GripperIOConfig`). A command is answered once every output it set reads
back as set in RTDE's ``actual_digital_output_bits`` (the controller applied it, not just received
it) and the fingers' settle time has passed; an output that does not read back is an error naming it.
"""

from __future__ import annotations

import threading
import time

from hal.drivers.ur_config import GripperIOConfig
from hal.drivers.ur_link import URLink
from hal.interfaces import (
    DeviceAlreadyConnectedError,
    DeviceError,
    DeviceNotConnectedError,
    DeviceUnavailableError,
    Gripper,
)
from hal.messages import GripperCommand, GripperState

_ANALOG_FULL_SCALE_V = 10.0
"""ur_rtde's setAnalogOutputVoltage takes a ratio of the output's 0-10 V range, not volts."""


class URGripper(Gripper):
    """The gripper on a :class:`URLink` the arm opened (connect the arm first)."""

    def __init__(self, config: GripperIOConfig, link: URLink) -> None:
        self.config = config
        self.link = link
        self._connected = False
        self._lock = threading.Lock()

    def connect(self) -> None:
        if self._connected:
            raise DeviceAlreadyConnectedError("UR gripper already connected")
        if not self.link.is_open:
            raise DeviceUnavailableError("UR gripper: the robot link is not open (the arm connects it first)")
        self._connected = True

    def close(self) -> None:
        self._connected = False

    @property
    def is_connected(self) -> bool:
        return self._connected

    def device_present(self) -> bool:
        return self._connected and self.link.present()

    def read_state(self) -> GripperState:
        if not self._connected:
            raise DeviceNotConnectedError("UR gripper is not connected; call connect() first")
        snap = self.link.snapshot()
        closed = bool(snap.digital_out >> self.config.close_valve.bit & 1)
        return GripperState(closed=closed, holding=closed, stamp=snap.stamp)

    def command(self, command: GripperCommand, timeout: float | None = None) -> GripperState:
        """Set the valves (and the pressure), wait for the read-back and the settle time; the state after."""
        if not self._connected:
            raise DeviceNotConnectedError("UR gripper is not connected; call connect() first")
        if not isinstance(command, GripperCommand):
            raise TypeError(f"command: expected a GripperCommand, got {type(command).__name__}")
        c = self.config
        wanted = {c.close_valve.bit: command.close}
        with self._lock:
            if c.pressure_output is not None and command.close:
                lo, hi = c.pressure_volts
                volts = lo + command.pressure * (hi - lo)
                self.link.set_output("analog_voltage", c.pressure_output, volts / _ANALOG_FULL_SCALE_V)
            if c.open_valve is not None and command.close:  # vent shut before the supply opens, and the reverse
                self._set(c.open_valve.kind, c.open_valve.index, False)
                wanted[c.open_valve.bit] = False
            self._set(c.close_valve.kind, c.close_valve.index, command.close)
            if c.open_valve is not None and not command.close:
                self._set(c.open_valve.kind, c.open_valve.index, True)
                wanted[c.open_valve.bit] = True
            self._await_readback(wanted, timeout)
            time.sleep(c.settle_s)
        return self.read_state()

    def _set(self, kind: str, index: int, on: bool) -> None:
        self.link.set_output(f"{kind}_digital", index, on)

    def _await_readback(self, wanted: dict[int, bool], timeout: float | None) -> None:
        limit = self.config.readback_timeout_s if timeout is None else min(timeout, self.config.readback_timeout_s)
        deadline = time.monotonic() + limit
        while True:
            bits = self.link.snapshot().digital_out
            wrong = [bit for bit, on in wanted.items() if bool(bits >> bit & 1) != on]
            if not wrong:
                return
            if time.monotonic() > deadline:
                names = ", ".join(f"bit {bit} (want {'on' if wanted[bit] else 'off'})" for bit in wrong)
                raise DeviceError(f"gripper outputs did not read back as set within {limit:g} s: {names} of "
                                  f"actual_digital_output_bits {bits:#x}")
            time.sleep(0.002)
