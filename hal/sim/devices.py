"""Simulated arm, gripper and camera that implement the HAL interfaces in-process (no zenoh).

Planners' tests use them directly; ``cell devices --sim`` puts them behind the zenoh servers. They
know nothing of shoes: the arm reports what it actually executed, the gripper when it closed or
opened, and the camera asks for a picture, all through :class:`hal.sim.hooks.WorldHooks`.

The arm runs a control loop at ``control_rate_hz`` (500 Hz, like the UR5e) in simulated time
(:class:`hal.sim.clock.SimClock`): it interpolates the trajectory (cubic Hermite when every point
has ``qd``, linear otherwise), checks for a stop request every cycle, and when the motion ends
(completed or cut short) hands the executed samples, one per cycle, to ``hooks.on_arm_motion``.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from hal.interfaces import (
    ARM_STOP_CAUSES,
    Camera,
    CommandRefusedError,
    DeviceAlreadyConnectedError,
    DeviceError,
    DeviceNotConnectedError,
    Gripper,
    SupervisedArm,
    WatchdogArm,
)
from hal.messages import (
    NEEDS_RESET,
    ArmMode,
    CameraInfo,
    CameraIntrinsics,
    D415_COLOR_640x480,
    GripperCommand,
    GripperState,
    JointState,
    JointTrajectory,
    MessageError,
    RgbdFrame,
)
from hal.robot import HOME_Q, RobotDescription
from hal.sim.clock import SimClock
from hal.sim.hooks import WorldHooks
from hal.trajectory_limits import START_TOLERANCE, validate_trajectory
from hal.trajectory_sampling import sample_trajectory

__all__ = ["SimArm", "SimCamera", "SimGripper", "validate_trajectory"]

DEFAULT_WATCHDOG_S = 0.5
"""The simulated arm's watchdog in ``cell devices --sim`` and the embedded station (real seconds)."""
_OWN_STALL_S = 0.02
"""A control cycle that came this much later than planned means the simulator itself was stalled."""


class _SimConnection:
    """connect/close/is_connected of a simulated device (no I/O: a flag the methods check)."""

    _device_name = "sim device"
    _connected = False

    def connect(self) -> None:
        if self._connected:
            raise DeviceAlreadyConnectedError(f"{self._device_name} is already connected")
        self._connected = True

    def close(self) -> None:
        self._connected = False

    @property
    def is_connected(self) -> bool:
        return self._connected

    def _require(self) -> None:
        if not self._connected:
            raise DeviceNotConnectedError(f"{self._device_name} is not connected: call connect() first")


@dataclass(frozen=True)
class MotionRecord:
    """What the last motion did: executed samples (sim s from its start, rad), how it ended, when."""

    t: NDArray[np.float64]
    q: NDArray[np.float64]
    outcome: str  # "completed", "stopped", "protective_stop", "emergency_stop", "watchdog"
    started_at: float  # sim time
    stop_requested_at: float | None  # sim time of the stop request, if any


class SimArm(_SimConnection, SupervisedArm, WatchdogArm):
    """A UR5e that executes joint trajectories in simulated time.

    Its state's ``wrench`` is what a flange force sensor reads of the payload: the weight of the shoe
    the gripper holds (``WorldHooks.payload_n``), straight down. The weight is read from the world only
    when it can change (:meth:`feel_payload`: after a motion, after a gripper action), so the state a
    500 Hz stream reads never waits on the world's physics.

    ``execute`` blocks the caller until the motion ends; ``stop``, ``protective_stop`` and
    ``emergency_stop`` may be called from another thread and take effect at the next control cycle.
    A second ``execute`` while one runs is refused (:class:`CommandRefusedError`), never queued.
    After a protective or emergency stop (or a fault) every ``execute`` is refused until ``reset()``.

    ``watchdog_s`` (real seconds, optional): during a motion, if ``heartbeat()`` was not called for
    that long the arm makes a protective stop (outcome ``watchdog``), as a real robot controller does
    when its host goes silent. It counts wall-clock time, not sim time, because what it watches is a
    controller process and its link, which live in real time whatever the simulator's time scale (at
    an infinite scale a motion takes almost no real time, so only a controller that is already
    silent when the motion starts can trip it). The watchdog can be set or cleared between motions.
    """

    def __init__(self, robot: RobotDescription, hooks: WorldHooks, clock: SimClock,
                 q0: tuple[float, ...] | NDArray[np.float64] = HOME_Q, *, control_rate_hz: float = 500.0,
                 start_tolerance: float = START_TOLERANCE, watchdog_s: float | None = None) -> None:
        if not control_rate_hz > 0:
            raise ValueError(f"control_rate_hz: expected a positive rate, got {control_rate_hz}")
        if watchdog_s is not None and not watchdog_s > 0:
            raise ValueError(f"watchdog_s: expected a positive time or None, got {watchdog_s}")
        q0_arr = np.array(q0, dtype=float)
        if q0_arr.shape != (len(robot.joint_names),) or not robot.limits.within_position(q0_arr):
            raise ValueError(f"q0: {q0_arr.tolist()} is not a valid {len(robot.joint_names)}-joint position "
                             "inside the limits")
        self.robot = robot
        self.hooks = hooks
        self.clock = clock
        self.cycle = 1.0 / control_rate_hz
        self.start_tolerance = start_tolerance
        self.watchdog_s = watchdog_s
        self._device_name = "sim arm"
        self._lock = threading.Lock()
        self._q = q0_arr
        self._qd = np.zeros_like(q0_arr)
        self._payload_n = 0.0
        self._mode = ArmMode.IDLE
        self._busy = False
        self._stop_reason: str | None = None
        self._stop_requested_at: float | None = None
        self._halted = threading.Event()
        self._halted.set()
        self._last_heartbeat = time.monotonic()
        self.last_motion: MotionRecord | None = None
        self.heartbeats = 0

    def close(self) -> None:
        """Stop a running motion and disconnect (safe twice).

        A running motion is asked to stop first and ends at its next control cycle (its execute then
        raises); close does not wait for that: a caller that waits for the disconnect from inside the
        control loop (a fault acted out mid-motion) would otherwise hold the loop up until a halt wait
        timed out (0.5 s of wall time per killed arm, at any time scale).
        """
        if self._connected and self._busy:
            self._request_stop("stopped", ArmMode.STOPPED)
        super().close()

    # ---------------------------------------------------------------- state

    def read_state(self) -> JointState:
        self._require()
        with self._lock:
            return JointState(tuple(self._q), tuple(self._qd), self._mode, self.clock.now(),
                              wrench=(0.0, 0.0, -self._payload_n, 0.0, 0.0, 0.0))

    def feel_payload(self) -> None:
        """Read the held weight from the world: it changes at a grasp or a release, or when a carried shoe
        slips during a motion (the gripper calls this after each action, the arm after each motion)."""
        weight = float(self.hooks.payload_n())  # outside the arm's lock: the world has its own
        with self._lock:
            self._payload_n = weight

    def read_state_since(self, wall_s: float, timeout: float | None = None) -> JointState:
        """The state now: read directly, it is never older than the call (no stream to lag behind)."""
        return self.read_state()

    @property
    def mode(self) -> ArmMode:
        with self._lock:
            return self._mode

    @property
    def is_moving(self) -> bool:
        return self._busy

    @property
    def stop_requested(self) -> bool:
        """The current motion has been told to end (True when idle): its loop halts at the next cycle.

        A fault fired from inside the control loop can wait for this, never for the halt itself.
        """
        return not self._busy or self._stop_reason is not None

    @property
    def is_executing(self) -> bool:
        """An execute is under way (same as ``is_moving``; the name SupervisedArm declares)."""
        return self._busy

    @property
    def last_stop_cause(self) -> str | None:
        """The last motion's outcome when the arm itself cut it short (ARM_STOP_CAUSES), else None."""
        record = self.last_motion
        return record.outcome if record is not None and record.outcome in ARM_STOP_CAUSES else None

    @property
    def last_stop_detail(self) -> str | None:
        """Why the last motion was cut short by the arm itself (a stop, the watchdog), or None.

        None when the last motion completed or was stopped on request (``stop()``): only a cause the
        operator must know about is reported.
        """
        record = self.last_motion
        if record is None or record.outcome in ("completed", "stopped", "timeout"):
            return None
        return f"the arm reports: motion {record.outcome.replace('_', ' ')} after {record.t[-1]:.3f} s"

    # ---------------------------------------------------------------- motion

    def execute(self, trajectory: JointTrajectory, timeout: float | None = None) -> JointState:
        """Run ``trajectory`` to its end; raise CommandRefusedError if refused or cut short.

        ``timeout`` is in real seconds; when it passes the arm is stopped and DeviceError raised.
        """
        self._require()
        with self._lock:
            if self._mode in NEEDS_RESET:
                raise CommandRefusedError(f"arm is in {self._mode.value}: execute is refused until reset()")
            if self._busy:
                raise CommandRefusedError("arm is already executing a trajectory: a second execute is refused "
                                          "(wait for the first to end or stop it)")
            try:
                validate_trajectory(trajectory, self.robot.limits, self._q, start_tolerance=self.start_tolerance)
            except MessageError as exc:
                raise CommandRefusedError(f"trajectory refused: {exc}") from exc
            self._busy = True
            self._mode = ArmMode.MOVING
            self._stop_reason = None
            self._stop_requested_at = None
            self._halted.clear()
        try:
            record = self._run(trajectory, None if timeout is None else time.monotonic() + timeout)
        finally:
            self._halted.set()
        force: float | None = None
        try:
            if len(record.t) >= 2:
                force = self.hooks.on_arm_motion(record.t, record.q)
                self.feel_payload()
        finally:
            with self._lock:
                self._busy = False
            self.last_motion = record
        final = replace(self.read_state(), contact_force_n=force)
        if record.outcome == "timeout":
            raise DeviceError(f"execute did not finish within {timeout} s (real time); the arm was stopped "
                              f"after {record.t[-1]:.3f} s of {trajectory.duration:.3f} s")
        if record.outcome != "completed":
            raise CommandRefusedError(
                f"motion {record.outcome.replace('_', ' ')} after {record.t[-1]:.3f} s of "
                f"{trajectory.duration:.3f} s; arm holds q={[round(v, 4) for v in final.q]}")
        return final

    def _run(self, traj: JointTrajectory, deadline: float | None) -> MotionRecord:
        """The control loop: one sample per cycle, a stop honoured at the next cycle."""
        duration = traj.duration
        n = max(1, math.ceil(duration / self.cycle - 1e-9))
        grid = np.minimum(np.arange(n + 1) * self.cycle, duration)
        q_all, qd_all = sample_trajectory(traj, grid)
        clock = self.clock
        start = clock.now()
        self._last_heartbeat = checked = time.monotonic()
        cycle_real = clock.real_seconds(self.cycle)
        wake = (start + grid).tolist()  # Python floats: the loop runs once per cycle, numpy scalars are slow
        sleep_until, lock = clock.sleep_until, self._lock
        executed = 1
        outcome = "completed"
        for k in range(1, n + 1):
            sleep_until(wake[k])
            reason = self._stop_reason
            if reason is None and self.watchdog_s is not None:
                now = time.monotonic()
                own_stall = now - checked - cycle_real - _OWN_STALL_S
                if own_stall > 0:  # this loop itself did not run (its process was descheduled): not
                    self._last_heartbeat += own_stall  # the controller's silence, so it is forgiven
                checked = now
                if now - self._last_heartbeat > self.watchdog_s:
                    reason = self._request_stop("watchdog", ArmMode.PROTECTIVE_STOP)
            if reason is None and deadline is not None and time.monotonic() > deadline:
                reason = self._request_stop("timeout", ArmMode.STOPPED)
            if reason is not None:
                outcome = reason
                break
            with lock:
                self._q = q_all[k]
                self._qd = qd_all[k]
            executed = k + 1
        with self._lock:
            self._qd = np.zeros_like(self._q)
            if outcome == "completed":
                self._mode = ArmMode.IDLE
                self._q = q_all[-1]
            stop_at = self._stop_requested_at
        return MotionRecord(grid[:executed].copy(), q_all[:executed].copy(), outcome, start,
                            None if stop_at is None else stop_at - start)

    def _request_stop(self, reason: str, mode: ArmMode) -> str:
        """Ask the loop to end the motion; set the mode the arm ends in (an e-stop is never downgraded)."""
        with self._lock:
            if self._busy and self._stop_reason is None:
                self._stop_reason = reason
                self._stop_requested_at = self.clock.now()
            if mode in NEEDS_RESET:
                if self._mode is not ArmMode.EMERGENCY_STOP:
                    self._mode = mode
            elif self._busy and self._mode not in NEEDS_RESET:
                self._mode = mode
        return reason

    def _wait_halted(self) -> None:
        # The loop sees the request at its next cycle; allow for a loaded machine.
        self._halted.wait(timeout=max(0.5, 20 * self.clock.real_seconds(self.cycle)))

    def stop(self) -> None:
        """Stop the current motion at the next control cycle and hold; no-op when idle.

        Returns once the arm has halted. The arm is ready again for the next execute (mode STOPPED).
        """
        self._require()
        if self._busy:
            self._request_stop("stopped", ArmMode.STOPPED)
            self._wait_halted()

    def protective_stop(self) -> None:
        """Fault injection: stop as a safety system would; execute is refused until reset()."""
        self._request_stop("protective_stop", ArmMode.PROTECTIVE_STOP)
        self._wait_halted()

    def emergency_stop(self) -> None:
        """Fault injection: emergency stop; execute is refused until reset()."""
        self._request_stop("emergency_stop", ArmMode.EMERGENCY_STOP)
        self._wait_halted()

    def fault(self) -> None:
        """Fault injection: the controller reports a fault (mode FAULT) until reset()."""
        with self._lock:
            self._mode = ArmMode.FAULT
            if self._busy and self._stop_reason is None:
                self._stop_reason = "fault"
                self._stop_requested_at = self.clock.now()
        self._wait_halted()

    def reset(self) -> None:
        """Clear a protective/emergency stop or fault (what the operator's reset button does).

        The simulated arm has no emergency-stop button to release: a reset is refused only while a
        motion runs.
        """
        self._require()
        with self._lock:
            if self._busy:
                raise CommandRefusedError("cannot reset while a motion is running")
            self._mode = ArmMode.IDLE

    def heartbeat(self) -> None:
        """Tell the watchdog the host is alive (only matters with ``watchdog_s``)."""
        self._last_heartbeat = time.monotonic()
        self.heartbeats += 1


class SimGripper(_SimConnection, Gripper):
    """The soft gripper: closing or opening takes ``settle_s`` sim seconds, then the world says if it holds.

    ``pressure`` is validated by :class:`GripperCommand` and recorded (``commands``, the latest
    ``HISTORY``), not simulated: the world hook decides holding from the arm pose alone
    (``WorldHooks.on_gripper`` carries no pressure and the world has no grip-force model), so a low
    pressure holds a shoe as firmly as full supply here.
    """

    HISTORY = 64
    """Commands kept in ``commands`` (oldest dropped first)."""

    def __init__(self, hooks: WorldHooks, arm: SimArm, *, settle_s: float = 0.3) -> None:
        if settle_s < 0:
            raise ValueError(f"settle_s: expected a non-negative time, got {settle_s}")
        self.hooks = hooks
        self.arm = arm
        self.settle_s = settle_s
        self._device_name = "sim gripper"
        self._lock = threading.Lock()
        """Guards the state only: read_state never waits for a command's settle time."""
        self._commanding = threading.Lock()
        """One command at a time."""
        self._state = GripperState(closed=False, holding=False, stamp=0.0)
        self.commands: list[GripperCommand] = []
        """What the gripper was commanded, oldest first (close and pressure as received)."""

    def read_state(self) -> GripperState:
        self._require()
        with self._lock:
            return GripperState(self._state.closed, self._state.holding, self.arm.clock.now())

    def command(self, command: GripperCommand, timeout: float | None = None) -> GripperState:
        self._require()
        if not isinstance(command, GripperCommand):
            raise TypeError(f"command: expected a GripperCommand, got {type(command).__name__}")
        with self._commanding:
            self.commands.append(command)
            del self.commands[:-self.HISTORY]
            self.arm.clock.sleep(self.settle_s)
            q = np.array(self.arm.read_state().q)
            holding = bool(self.hooks.on_gripper(command.close, q))
            self.arm.feel_payload()
            with self._lock:
                self._state = GripperState(closed=command.close, holding=holding, stamp=self.arm.clock.now())
                return self._state


class SimCamera(_SimConnection, Camera):
    """An RGB-D camera whose frames are ``hooks.render()`` of the world now."""

    def __init__(self, hooks: WorldHooks, intrinsics: CameraIntrinsics = D415_COLOR_640x480,
                 clock: SimClock | None = None, *, name: str = "sim-d415") -> None:
        self.hooks = hooks
        self.intrinsics = intrinsics
        self.clock = clock if clock is not None else SimClock()
        self.name = name
        self._device_name = "sim camera"
        self._lock = threading.Lock()
        self._seq = 0

    def info(self) -> CameraInfo:
        self._require()
        return CameraInfo(self.intrinsics, 0.001, self.name)

    def read(self, timeout: float | None = None) -> RgbdFrame:
        self._require()
        with self._lock:
            color, depth = self.hooks.render()
            self._seq += 1
            try:
                return RgbdFrame(color, depth, self.intrinsics, self.clock.now(), self._seq)
            except MessageError as exc:
                raise DeviceError(f"the renderer returned a frame that does not fit the camera: {exc}") from exc
