"""What the UR5e and gripper drivers need to know about a station: address, limits, the IO map.

Validated on construction, each error naming its field, so a typo in station.toml (cell/config.py
maps its ``[arm]`` and ``[gripper]`` tables onto these) is refused before anything is sent.
"""

from __future__ import annotations

import ipaddress
import math
from dataclasses import dataclass

from hal.robot import UR5E_LIMITS
from hal.trajectory_limits import START_TOLERANCE

OUTPUT_KINDS = ("tool", "standard")
"""Where a valve hangs: the tool flange's digital outputs (0-1) or the control box's standard ones (0-7)."""
_OUTPUT_COUNT = {"tool": 2, "standard": 8}
TOOL_OUTPUT_BIT_OFFSET = 16
"""Tool digital outputs are bits 16-17 of RTDE's ``actual_digital_output_bits``; standard ones bits 0-7."""


_WATCHDOG_MARGIN_S = 0.05
"""Slack over the longest servoStop for the robot's watchdog, which is not kicked while the arm brakes."""


def _positive(field: str, value: object, lo: float = 0.0, hi: float = math.inf) -> None:
    if (isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value)
            or not lo < value <= hi):
        raise ValueError(f"{field}: expected a number in ({lo:g}, {hi:g}], got {value!r}")


@dataclass(frozen=True)
class URArmConfig:
    """How to reach and drive the UR5e.

    The motion is streamed with ``servoJ`` at the RTDE rate: the controller plans jerk-limited
    trajectories (ruckig) that the device checks and samples at 500 Hz (hal/trajectory_sampling.py),
    so the robot follows exactly the checked curve and a stop or a safety event is acted on within
    one 2 ms cycle. ``moveJ`` through waypoints would re-plan the path inside the controller with its
    own blends, so what ran would not be what was checked.

    ``speed_fraction`` scales the UR5e's joint speed limits (what a first run at reduced speed sets);
    a trajectory faster than that is refused, never slowed down. ``workspace_min``/``workspace_max``
    bound the TCP (base frame, metres) at every 2 ms sample. ``watchdog_s``: a motion is stopped
    when the controller's heartbeat is older than this; the driver also arms the controller's own
    RTDE watchdog with it, so if this process dies the robot stops its program by itself. It must
    outlast a ``servoStop`` from top speed (the worker cannot kick while the robot brakes).
    """

    host: str
    rtde_frequency_hz: float = 500.0
    servo_lookahead_s: float = 0.1
    servo_gain: float = 300.0
    speed_fraction: float = 1.0
    workspace_min: tuple[float, float, float] = (-0.9, -0.9, -0.02)
    workspace_max: tuple[float, float, float] = (0.9, 0.9, 1.0)
    watchdog_s: float = 0.5
    stop_deceleration: float = 10.0
    settle_tolerance_rad: float = 5e-4
    """How close to the trajectory's end a motion must settle: under half the start tolerance the next
    segment of a skill is checked against (hal.trajectory_limits.START_TOLERANCE), as it was planned there."""
    settle_timeout_s: float = 1.0
    connect_timeout_s: float = 15.0
    probe_timeout_s: float = 2.0
    serial: str | None = None
    """The robot's serial number (dashboard ``get serial number``); another robot is refused. None: not checked."""

    def __post_init__(self) -> None:
        check_host("host", self.host)
        _positive("rtde_frequency_hz", self.rtde_frequency_hz, 0.0, 500.0)
        if not 0.03 <= self.servo_lookahead_s <= 0.2:  # URScript servoj's bounds
            raise ValueError(f"servo_lookahead_s: expected 0.03..0.2 s (URScript servoj), got {self.servo_lookahead_s!r}")
        if not 100 <= self.servo_gain <= 2000:
            raise ValueError(f"servo_gain: expected 100..2000 (URScript servoj), got {self.servo_gain!r}")
        _positive("speed_fraction", self.speed_fraction, 0.0, 1.0)
        for field in ("workspace_min", "workspace_max"):
            value = getattr(self, field)
            if len(value) != 3 or not all(isinstance(v, int | float) and math.isfinite(v) for v in value):
                raise ValueError(f"{field}: expected three finite numbers (x, y, z in metres), got {value!r}")
        if not all(lo < hi for lo, hi in zip(self.workspace_min, self.workspace_max, strict=True)):
            raise ValueError(f"workspace_min {self.workspace_min} must be below workspace_max {self.workspace_max} "
                             "on every axis")
        _positive("watchdog_s", self.watchdog_s, 0.0, 10.0)
        _positive("stop_deceleration", self.stop_deceleration, 0.0, 40.0)
        _positive("settle_tolerance_rad", self.settle_tolerance_rad, 0.0, START_TOLERANCE / 2)
        for field in ("settle_timeout_s", "connect_timeout_s", "probe_timeout_s"):
            _positive(field, getattr(self, field), 0.0, 600.0)
        stop_s = max(self.velocity_limits) / self.stop_deceleration
        if self.watchdog_s < stop_s + _WATCHDOG_MARGIN_S:
            raise ValueError(f"watchdog_s: {self.watchdog_s} s is shorter than a servoStop from the station's top "
                             f"speed ({stop_s:.3f} s at {self.stop_deceleration} rad/s^2) plus "
                             f"{_WATCHDOG_MARGIN_S} s: the robot's watchdog would fire while the arm brakes")
        if self.serial is not None and (not isinstance(self.serial, str) or not self.serial.strip()):
            raise ValueError(f"serial: expected the robot's serial number as a non-empty string, got {self.serial!r}")

    @property
    def velocity_limits(self) -> tuple[float, ...]:
        return tuple(v * self.speed_fraction for v in UR5E_LIMITS.velocity)


@dataclass(frozen=True)
class DigitalOutput:
    """One digital output of the robot: ``kind`` (tool | standard) and its index."""

    kind: str
    index: int

    def __post_init__(self) -> None:
        if self.kind not in OUTPUT_KINDS:
            raise ValueError(f"kind: expected one of {', '.join(OUTPUT_KINDS)}, got {self.kind!r}")
        count = _OUTPUT_COUNT[self.kind]
        if isinstance(self.index, bool) or not isinstance(self.index, int) or not 0 <= self.index < count:
            raise ValueError(f"index: a {self.kind} digital output is 0..{count - 1}, got {self.index!r}")

    @property
    def bit(self) -> int:
        """Its bit in ``actual_digital_output_bits``."""
        return self.index + (TOOL_OUTPUT_BIT_OFFSET if self.kind == "tool" else 0)

    def __str__(self) -> str:
        return f"{self.kind} digital output {self.index}"


@dataclass(frozen=True)
class GripperIOConfig:
    """Which output does what for the soft pneumatic gripper.

    ``close_valve`` on inflates the fingers (grasp); ``open_valve``, if wired, vents them (release)
    and is switched opposite to it. ``pressure_output`` (0 or 1: a standard analog output, voltage
    mode), if wired, sets the supply regulator: ``pressure`` 0..1 maps linearly onto
    ``pressure_volts`` (min, max). ``settle_s`` is how long the fingers take to inflate or vent; a
    command answers once the outputs read back as set and that time has passed. There is no
    pressure or contact sensor on this gripper: ``holding`` reports whether the fingers are closed.
    """

    close_valve: DigitalOutput
    open_valve: DigitalOutput | None = None
    pressure_output: int | None = None
    pressure_volts: tuple[float, float] = (0.0, 10.0)
    settle_s: float = 0.3
    readback_timeout_s: float = 0.5

    def __post_init__(self) -> None:
        if self.open_valve is not None and self.open_valve == self.close_valve:
            raise ValueError(f"open_valve: {self.open_valve} is also the close valve")
        if self.pressure_output is not None and self.pressure_output not in (0, 1):
            raise ValueError(f"pressure_output: a standard analog output is 0 or 1, got {self.pressure_output!r}")
        lo, hi = self.pressure_volts
        if not 0.0 <= lo < hi <= 10.0:
            raise ValueError(f"pressure_volts: expected 0 <= min < max <= 10 V, got {self.pressure_volts!r}")
        _positive("settle_s", self.settle_s, -1e-12, 10.0)
        _positive("readback_timeout_s", self.readback_timeout_s, 0.0, 10.0)


def check_host(field: str, host: object) -> str:
    """An IPv4 address or a host name; raises ValueError naming ``field``."""
    if not isinstance(host, str) or not host.strip():
        raise ValueError(f"{field}: expected the robot's IP address or host name, got {host!r}")
    try:
        ipaddress.ip_address(host)
    except ValueError:
        if not all(part and (part.replace("-", "").isalnum()) for part in host.split(".")):
            raise ValueError(f"{field}: {host!r} is neither an IP address nor a host name") from None
    return host
