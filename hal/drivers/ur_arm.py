"""The UR5e behind :class:`hal.interfaces.Arm`, over ur_rtde in a worker process (hal/drivers/ur_link.py).

``ArmServer`` serves a :class:`URArm` on the keys and schemas of the simulated arm (docs/hal.md):
``arm/state`` at the state rate with the robot's own q, qd and mode, ``arm/execute`` streamed with
servoJ, ``arm/stop``, ``arm/reset``, the controller heartbeat feeding the watchdog.

The robot's safety system is the truth about its mode: a protective or safeguard stop reads as
``protective_stop``, an emergency stop as ``emergency_stop``, a violation, fault, lost link or a
control script that stopped as ``fault``; each refuses every execute until :meth:`URArm.reset`,
which never moves the arm: an interrupted motion is not resumed, the controller plans anew.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, replace

import numpy as np

from hal.drivers import ur_worker as w
from hal.drivers.ur_config import URArmConfig
from hal.drivers.ur_link import RobotSnapshot, URLink
from hal.interfaces import (
    CommandRefusedError,
    DeviceAlreadyConnectedError,
    DeviceError,
    DeviceNotConnectedError,
    DeviceUnavailableError,
    WatchdogArm,
)
from hal.messages import NEEDS_RESET, ArmMode, JointState, JointTrajectory, MessageError
from hal.robot import JointLimits, RobotDescription, default_robot
from hal.trajectory_limits import START_TOLERANCE, validate_trajectory
from hal.trajectory_sampling import sample_trajectory

_MOTION_MARGIN_S = 5.0
"""How much longer than the trajectory (plus settling) an execute waits before it stops the arm."""


_RESET_WAIT_S = 5.0
"""How long a reset waits for the robot's state to show it ready (the control script takes a moment to start)."""
_POWER_UP_WAIT_S = 30.0
"""Power on and brake release take seconds on a real UR5e (the brakes click one joint at a time)."""
_POWERED_DOWN = frozenset({3, 4, 5})
"""Robot modes POWER_OFF, POWER_ON, IDLE (brakes on): what an emergency stop leaves once the button is released."""
_STOP_WAIT_S = 2.0
"""How long ``stop`` waits for the worker to report the halt (servoStop decelerates in well under 0.5 s)."""


@dataclass
class _LastMotion:
    outcome: str
    detail: str


def robot_mode(snapshot: RobotSnapshot) -> tuple[ArmMode, str | None]:
    """The HAL's mode for the controller's own safety and robot modes, and for a person what it means."""
    safety = snapshot.safety_mode
    if safety in (w.SAFETY_SYSTEM_EMERGENCY_STOP, w.SAFETY_ROBOT_EMERGENCY_STOP):
        return ArmMode.EMERGENCY_STOP, "emergency stop pressed"
    if safety == w.SAFETY_PROTECTIVE_STOP:
        return ArmMode.PROTECTIVE_STOP, "protective stop"
    if safety == w.SAFETY_SAFEGUARD_STOP:
        return ArmMode.PROTECTIVE_STOP, "safeguard stop (a safety input is open)"
    if safety in (w.SAFETY_VIOLATION, w.SAFETY_FAULT, w.SAFETY_RECOVERY):
        name = {w.SAFETY_VIOLATION: "violation", w.SAFETY_FAULT: "fault", w.SAFETY_RECOVERY: "recovery"}[safety]
        return ArmMode.FAULT, f"safety system in {name} mode: see the teach pendant"
    if snapshot.robot_mode != w.ROBOT_MODE_RUNNING:
        return ArmMode.FAULT, (f"robot mode {snapshot.robot_mode}, not running (7): power on and release the "
                               "brakes on the teach pendant")
    return ArmMode.IDLE, None


class URArm(WatchdogArm):
    """A UR5e on one :class:`URLink` (shared with the gripper; the arm owns its lifecycle)."""

    def __init__(self, config: URArmConfig, link: URLink | None = None, *,
                 robot: RobotDescription | None = None, start_tolerance: float = START_TOLERANCE) -> None:
        self.config = config
        self.link = link if link is not None else URLink(config)
        self.robot = robot or default_robot()
        self.limits = JointLimits(lower=self.robot.limits.lower, upper=self.robot.limits.upper,
                                  velocity=config.velocity_limits, acceleration=self.robot.limits.acceleration,
                                  jerk=self.robot.limits.jerk)
        self.start_tolerance = start_tolerance
        self._connected = False
        self._busy = False
        self._idle = threading.Event()
        self._idle.set()
        self._lock = threading.Lock()
        self._latched: tuple[ArmMode, str] | None = None
        """The mode this driver holds until reset, and why, where the robot itself does not say (a watchdog stop)."""
        self._last: _LastMotion | None = None
        self._data = self.robot.create_data()

    # ---------------------------------------------------------------- lifecycle

    def connect(self) -> None:
        if self._connected:
            raise DeviceAlreadyConnectedError("UR arm already connected")
        if not self.link.is_open:
            self.link.connect()
        self._connected = True
        self._latched = None

    def close(self) -> None:
        if not self._connected:
            return
        self._connected = False
        self.link.request_stop()
        self.link.close()

    @property
    def is_connected(self) -> bool:
        return self._connected

    def device_present(self) -> bool:
        return self._connected and self.link.present()

    # ---------------------------------------------------------------- state

    def read_state(self) -> JointState:
        self._require()
        snap = self.link.snapshot()
        mode, _ = self.mode_now(snap)
        return JointState(snap.q, snap.qd, mode, snap.stamp, wrench=snap.tcp_force, safety_bits=snap.safety_bits)

    def mode_now(self, snap: RobotSnapshot | None = None) -> tuple[ArmMode, str | None]:
        """The arm's mode and why, from the robot's state, the link, and what this driver latched."""
        snap = snap or self.link.snapshot()
        if self.link.lost is not None or not self.link.present(snap):
            return ArmMode.FAULT, f"link to the robot lost: {self.link.lost or 'no fresh state'}"
        mode, why = robot_mode(snap)
        if mode is not ArmMode.IDLE:
            return mode, why
        if self._latched is not None:
            return self._latched
        if self._busy:
            return ArmMode.MOVING, None
        if self._last is not None and self._last.outcome == "stopped":
            return ArmMode.STOPPED, None
        return ArmMode.IDLE, None

    @property
    def last_stop_cause(self) -> str | None:
        last = self._last
        if last is None or last.outcome in ("completed", "stopped"):
            return None
        return "fault" if last.outcome == "lost" else last.outcome

    @property
    def last_stop_detail(self) -> str | None:
        last = self._last
        return None if last is None or last.outcome in ("completed", "stopped") else last.detail

    def heartbeat(self) -> None:
        self.link.heartbeat()

    # ---------------------------------------------------------------- motion

    def execute(self, trajectory: JointTrajectory, timeout: float | None = None) -> JointState:
        """Check, sample at the servo period and stream ``trajectory``; raise CommandRefusedError if cut short."""
        self._require()
        with self._lock:
            if self._busy:
                raise CommandRefusedError("arm is already executing a trajectory: a second execute is refused")
            mode, why = self.mode_now()
            if mode in NEEDS_RESET:
                raise CommandRefusedError(f"arm is in {mode.value} ({why}): execute is refused until reset()")
            q_samples, period = self._checked_samples(trajectory, np.array(self.link.snapshot().q))
            self._busy = True
            self._idle.clear()
        budget = trajectory.duration + self.config.settle_timeout_s + _MOTION_MARGIN_S
        try:
            outcome, info = self.link.execute(w.Motion(q_samples, period), budget if timeout is None else timeout)
        except DeviceUnavailableError as exc:
            self._last = _LastMotion("lost", str(exc))
            raise CommandRefusedError(f"motion cut short: {exc}") from exc
        finally:
            with self._lock:
                self._busy = False
                self._idle.set()
        detail = str(info.get("detail", "")) if isinstance(info, dict) else str(info)
        self._last = _LastMotion(outcome, detail)
        if outcome == "watchdog":  # what the simulated arm does too: a protective stop until reset
            self._latched = (ArmMode.PROTECTIVE_STOP, f"watchdog: {detail}")
        elif outcome == "fault":
            self._latched = (ArmMode.FAULT, detail)
        if outcome != "completed":
            final = self.read_state()
            ran = info.get("ran_s", 0.0) if isinstance(info, dict) else 0.0
            raise CommandRefusedError(f"motion {outcome.replace('_', ' ')} after {ran:.3f} s of "
                                      f"{trajectory.duration:.3f} s ({detail}); arm holds "
                                      f"q={[round(v, 4) for v in final.q]}")
        felt = info.get("peak_force_n") if isinstance(info, dict) else None
        return replace(self.read_state(), contact_force_n=float(felt) if isinstance(felt, (int, float)) else None)

    def _checked_samples(self, trajectory: JointTrajectory, q_now: np.ndarray) -> tuple[np.ndarray, float]:
        """The servo samples of a trajectory that passed every check, or CommandRefusedError naming the first failure."""
        try:  # the robot's own limits; the station's reduced speed is checked on the samples below, by name
            validate_trajectory(trajectory, self.robot.limits, q_now, start_tolerance=self.start_tolerance)
        except MessageError as exc:
            raise CommandRefusedError(f"trajectory refused: {exc}") from exc
        period = 1.0 / self.config.rtde_frequency_hz
        n = max(1, int(np.ceil(trajectory.duration / period - 1e-9)))
        t = np.minimum(np.arange(1, n + 1) * period, trajectory.duration)
        q, qd = sample_trajectory(trajectory, t)
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd))):
            raise CommandRefusedError("trajectory refused: sampling it gave a non-finite position or velocity")
        over = np.abs(qd) > np.asarray(self.limits.velocity) * 1.001
        if np.any(over):
            i, j = (int(v) for v in np.argwhere(over)[0])
            raise CommandRefusedError(f"trajectory refused: joint {j} at t={t[i]:.3f} s moves {qd[i, j]:.3f} rad/s, "
                                      f"over the station's limit {self.limits.velocity[j]:.3f} "
                                      f"(speed_fraction {self.config.speed_fraction})")
        lo, hi = np.asarray(self.config.workspace_min), np.asarray(self.config.workspace_max)
        for q_i, t_i in zip(q, t, strict=True):
            self._check_workspace(q_i, float(t_i), lo, hi)
        return q, period

    def _check_workspace(self, q: np.ndarray, t: float, lo: np.ndarray, hi: np.ndarray) -> None:
        p = self.robot.tcp_pose(q, self._data)[:3, 3]
        if np.any(p < lo) or np.any(p > hi):
            raise CommandRefusedError(
                f"trajectory refused: the TCP at t={t:.3f} s would be at {np.round(p, 3).tolist()} m, outside the "
                f"station's workspace {list(lo)}..{list(hi)}")

    def stop(self) -> None:
        """End the motion under way at the next servo cycle and wait until it has (no-op when idle)."""
        self._require()
        if self._busy:
            self.link.request_stop()
            if not self._idle.wait(_STOP_WAIT_S):
                raise DeviceError(f"the arm did not report its halt within {_STOP_WAIT_S} s of the stop")

    def reset(self) -> None:
        """Clear what the robot allows from software: unlock a protective stop, restart the control script.

        Refused, saying what a person must do, while the emergency stop is pressed, a motion runs, or the
        robot is not powered; a lost link is reconnected. The arm does not move.
        """
        self._require()
        if self._busy:
            raise CommandRefusedError("arm/reset refused: a motion is running; stop it first")
        if self.link.lost is not None or not self.link.present():
            self.link.close()
            try:
                self.link.connect()
            except DeviceError as exc:
                raise CommandRefusedError(f"the robot is still unreachable: {exc}") from exc
            self._latched = None
            self._last = None
            return
        snap = self.link.snapshot()
        mode, why = robot_mode(snap)
        if mode is ArmMode.EMERGENCY_STOP:
            raise CommandRefusedError("the emergency stop is pressed: release the button, then reset again")
        if mode is ArmMode.FAULT and snap.robot_mode in _POWERED_DOWN and snap.safety_mode == w.SAFETY_NORMAL:
            self._power_up()  # after a released emergency stop: the operator's reset is the restart
        elif mode is ArmMode.FAULT:
            raise CommandRefusedError(f"the robot cannot be reset from software: {why}")
        if mode is ArmMode.PROTECTIVE_STOP:
            answer, detail = self.link.arm_request("dashboard", "unlockProtectiveStop")
            if answer != "ok":
                raise CommandRefusedError(f"the protective stop could not be cleared: {detail} (UR controllers "
                                          "allow it 5 s after the stop at the earliest)")
        if not snap.program_running or mode is not ArmMode.IDLE or self._latched is not None:
            answer, detail = self.link.arm_request("restart_script", timeout_s=10.0)
            if answer != "ok":
                raise CommandRefusedError(f"the control script did not restart: {detail}")
        self._await_ready()
        self._latched = None
        self._last = None

    def _power_up(self) -> None:
        """Power on and release the brakes (dashboard), each awaited in the robot mode it leads to."""
        for call, mode in (("powerOn", w.ROBOT_MODE_IDLE), ("brakeRelease", w.ROBOT_MODE_RUNNING)):
            answer, detail = self.link.arm_request("dashboard", call, timeout_s=_RESET_WAIT_S)
            if answer != "ok":
                raise CommandRefusedError(f"the robot did not accept {call}: {detail}")
            deadline = time.monotonic() + _POWER_UP_WAIT_S
            while self.link.snapshot().robot_mode < mode:
                if time.monotonic() > deadline:
                    raise CommandRefusedError(f"the robot did not reach robot mode {mode} within {_POWER_UP_WAIT_S} s "
                                              f"of {call}: power it on from the teach pendant")
                time.sleep(0.01)

    def _await_ready(self) -> None:
        """Wait until the robot's state says it is ready: safety normal, running, the control script playing."""
        deadline = time.monotonic() + _RESET_WAIT_S
        while True:
            snap = self.link.snapshot()
            mode, why = robot_mode(snap)
            if mode is ArmMode.IDLE and snap.program_running:
                return
            if time.monotonic() > deadline:
                raise CommandRefusedError(f"the robot did not become ready within {_RESET_WAIT_S} s of the reset: "
                                          f"{why or 'the control script is not running'}")
            time.sleep(0.01)

    def _require(self) -> None:
        if not self._connected:
            raise DeviceNotConnectedError("UR arm is not connected; call connect() first")
