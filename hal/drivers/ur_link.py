"""The driver's side of the link to a UR controller: a worker process, waited on with timeouts.

:class:`URLink` probes the controller's RTDE and dashboard ports on plain sockets, then starts
hal/drivers/ur_worker.py in a spawned child that builds the ur_rtde interfaces. Whatever the child
does (blocks in a constructor, crashes, loses the link) this side only ever waits with a timeout,
then kills it and says why: nothing of ur_rtde runs in the device server's process, so a robot that
hangs never freezes the camera, the zenoh session or the reply to an operator's stop.

The arm (hal/drivers/ur_arm.py) and the gripper (hal/drivers/ur_gripper.py) share one link: one
set of RTDE connections to one controller, as on the robot's network there is one controller.
"""

from __future__ import annotations

import multiprocessing as mp
import threading
import time
from dataclasses import dataclass
from multiprocessing.connection import Connection
from typing import Any

from hal.drivers import ur_worker as w
from hal.drivers.rtde_probe import probe_dashboard, probe_rtde
from hal.drivers.ur_config import URArmConfig
from hal.interfaces import DeviceError, DeviceUnavailableError

_CONTEXT = mp.get_context("spawn")  # never fork: the parent runs zenoh's and numpy's threads


class WrongRobotError(DeviceUnavailableError):
    """A UR controller answers, but its serial number is not the one the station config names."""


@dataclass(frozen=True)
class RobotSnapshot:
    """One sample of the controller's state as the worker last copied it."""

    seq: int
    wall: float
    """When (``time.time()``) the robot's clock last moved: the newest real sample, not the newest read."""
    stamp: float
    q: tuple[float, ...]
    qd: tuple[float, ...]
    tcp_force: tuple[float, ...]
    robot_mode: int
    safety_mode: int
    safety_bits: int
    runtime_state: int
    robot_status: int
    digital_out: int
    analog_out: tuple[float, float]
    digital_in: int
    connected: bool

    @property
    def program_running(self) -> bool:
        return bool(self.robot_status & w.ROBOT_STATUS_PROGRAM_RUNNING)

    @property
    def age_s(self) -> float:
        return time.time() - self.wall


@dataclass(frozen=True)
class RobotIdentity:
    serial: str
    model: str
    software: str


class URLink:
    """One UR controller behind a worker process; ``connect`` then the arm's and gripper's requests."""

    def __init__(self, config: URArmConfig) -> None:
        self.config = config
        self.identity: RobotIdentity | None = None
        self._process: Any = None
        self._state: Any = None
        self._heartbeat: Any = None
        self._stop: Any = None
        self._arm: Connection | None = None
        self._io: Connection | None = None
        self._arm_lock = threading.Lock()
        self._io_lock = threading.Lock()
        self.lost: str | None = None
        """Why the link ended, once it has (the worker died, the robot went away); None while it works."""

    # ---------------------------------------------------------------- lifecycle

    def connect(self) -> RobotIdentity:
        """Probe, start the worker, wait for its ur_rtde interfaces; raises DeviceUnavailableError saying why."""
        host, c = self.config.host, self.config
        for probe in (probe_rtde, probe_dashboard):
            result = probe(host, c.probe_timeout_s)
            if not result.ok:
                raise DeviceUnavailableError(f"UR controller at {host}: {result.detail}")
        self._state = _CONTEXT.Array("d", w.STATE_SIZE)
        self._heartbeat = _CONTEXT.Value("d", time.monotonic())
        self._stop = _CONTEXT.Event()
        arm_parent, arm_child = _CONTEXT.Pipe()
        io_parent, io_child = _CONTEXT.Pipe()
        options = w.WorkerOptions(host, c.rtde_frequency_hz, c.servo_lookahead_s, c.servo_gain, c.watchdog_s,
                                  c.stop_deceleration, c.settle_tolerance_rad, c.settle_timeout_s)
        self._process = _CONTEXT.Process(target=w.run, name=f"ur-link-{host}", daemon=True,
                                         args=(options, self._state, self._heartbeat, self._stop, arm_child, io_child))
        self._process.start()
        arm_child.close()
        io_child.close()
        self._arm, self._io = arm_parent, io_parent
        self.lost = None
        try:
            if not arm_parent.poll(c.connect_timeout_s):
                raise DeviceUnavailableError(
                    f"UR controller at {host}: its ports answer, but the ur_rtde interfaces did not connect within "
                    f"{c.connect_timeout_s:g} s (is the robot in remote control, powered on, the brakes released?)")
            kind, detail = arm_parent.recv()
        except (EOFError, OSError):
            kind, detail = "failed", f"the link process ended (exit code {self._process.exitcode})"
        except DeviceUnavailableError:
            self.close()
            raise
        if kind != "ready":
            self.close()
            raise DeviceUnavailableError(f"UR controller at {host}: connecting failed: {detail}")
        self.identity = RobotIdentity(**detail)
        if c.serial is not None and self.identity.serial != c.serial:
            found = self.identity.serial
            self.close()
            raise WrongRobotError(f"UR controller at {host} has serial number {found!r}, the station config names "
                                  f"{c.serial!r}: wrong robot or wrong address")
        deadline = time.monotonic() + c.connect_timeout_s
        while self.snapshot().seq == 0:  # the first state sample: from here on read_state is real
            if time.monotonic() > deadline or not self._process.is_alive():
                self.close()
                raise DeviceUnavailableError(f"UR controller at {host}: connected, but no state came within "
                                             f"{c.connect_timeout_s:g} s")
            time.sleep(0.01)
        return self.identity

    def close(self) -> None:
        """Ask the worker to stop its script and disconnect; kill it if it does not within 3 s (safe twice)."""
        process, self._process = self._process, None
        if process is None:
            return
        if self._arm is not None and process.is_alive():
            try:
                with self._arm_lock:
                    self._arm.send(("close", None))
            except (OSError, EOFError, ValueError):
                pass
        process.join(3.0)
        if process.is_alive():
            process.kill()
            process.join(3.0)
        for conn in (self._arm, self._io):
            if conn is not None:
                conn.close()
        self._arm = self._io = None

    @property
    def is_open(self) -> bool:
        return self._process is not None

    def present(self, snap: RobotSnapshot | None = None) -> bool:
        """The worker runs and its state (``snap``, else the latest) is fresh and connected: ``device_present``."""
        if self._process is None or not self._process.is_alive():
            return False
        snap = snap or self.snapshot()
        return snap.connected and snap.age_s < self.stale_after_s

    @property
    def stale_after_s(self) -> float:
        """A state sample older than this means the link is gone (50 RTDE cycles, at least 0.25 s)."""
        return max(0.25, 50.0 / self.config.rtde_frequency_hz)

    # ---------------------------------------------------------------- state and heartbeat

    def snapshot(self) -> RobotSnapshot:
        if self._state is None:
            raise DeviceUnavailableError("the UR link is not connected")
        with self._state.get_lock():
            s = list(self._state[:])
        return RobotSnapshot(
            seq=int(s[w.SEQ]), wall=s[w.WALL], stamp=s[w.STAMP], q=tuple(s[w.Q]), qd=tuple(s[w.QD]),
            tcp_force=tuple(s[w.TCP_FORCE]), robot_mode=int(s[w.ROBOT_MODE]), safety_mode=int(s[w.SAFETY_MODE]),
            safety_bits=int(s[w.SAFETY_BITS]), runtime_state=int(s[w.RUNTIME_STATE]),
            robot_status=int(s[w.ROBOT_STATUS]), digital_out=int(s[w.DIGITAL_OUT]),
            analog_out=(s[w.ANALOG_OUT0], s[w.ANALOG_OUT1]), digital_in=int(s[w.DIGITAL_IN]),
            connected=bool(s[w.CONNECTED]))

    def heartbeat(self) -> None:
        """The controller is alive: the worker keeps kicking the robot's watchdog and the motion goes on."""
        if self._heartbeat is not None:
            self._heartbeat.value = time.monotonic()

    # ---------------------------------------------------------------- requests

    def execute(self, motion: w.Motion, timeout_s: float) -> tuple[str, dict[str, Any]]:
        """Stream ``motion``; returns (outcome, info). Raises DeviceUnavailableError if the link ends."""
        with self._arm_lock:
            self._stop.clear()
            return self._ask(self._arm, ("execute", motion), timeout_s, on_timeout=self.request_stop)

    def request_stop(self) -> None:
        """The motion under way ends at the worker's next cycle (servoStop); returns at once."""
        if self._stop is not None:
            self._stop.set()

    def arm_request(self, request: str, argument: Any = None, timeout_s: float = 5.0) -> tuple[str, Any]:
        """``unlock``, ``restart_script``, ``identity`` or ``dashboard`` (a raw dashboard command line)."""
        if not self._arm_lock.acquire(timeout=timeout_s):
            raise DeviceError(f"{request}: the arm link is busy with a motion")
        try:
            return self._ask(self._arm, (request, argument), timeout_s)
        finally:
            self._arm_lock.release()

    def set_output(self, kind: str, index: int, value: bool | float, timeout_s: float = 1.0) -> None:
        """Set one output (``standard_digital``, ``tool_digital``, ``analog_voltage``); raises DeviceError if refused."""
        with self._io_lock:
            answer, detail = self._ask(self._io, (kind, index, value), timeout_s)
        if answer != "ok":
            raise DeviceError(f"setting {kind} output {index} to {value}: {detail}")

    def _ask(self, conn: Connection | None, request: tuple[Any, ...], timeout_s: float,
             on_timeout: Any = None) -> tuple[str, Any]:
        if conn is None or self._process is None:
            raise DeviceUnavailableError(f"UR link to {self.config.host} is not connected"
                                         + (f" ({self.lost})" if self.lost else ""))
        try:
            conn.send(request)
            deadline = time.monotonic() + timeout_s
            while not conn.poll(0.05):
                if not self._process.is_alive():
                    raise EOFError
                if time.monotonic() > deadline:
                    if on_timeout is not None:  # a motion that overran: stop it, then give it a moment to say so
                        on_timeout()
                        on_timeout = None
                        deadline = time.monotonic() + 1.0
                        continue
                    self._lose(f"the link process did not answer {request[0]!r} within {timeout_s:g} s")
                    raise DeviceUnavailableError(f"UR link to {self.config.host}: {self.lost}")
            kind, detail = conn.recv()
        except (EOFError, OSError, BrokenPipeError):
            self._lose(f"the link process ended (exit code {self._process.exitcode if self._process else '?'})")
            raise DeviceUnavailableError(f"UR link to {self.config.host}: {self.lost}") from None
        if kind == "lost":
            self._lose(str(detail))
            raise DeviceUnavailableError(f"UR link to {self.config.host}: {self.lost}")
        return kind, detail

    def _lose(self, why: str) -> None:
        self.lost = self.lost or why
        process = self._process
        if process is not None and process.is_alive():
            process.kill()
            process.join(3.0)

