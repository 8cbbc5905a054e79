"""The process that owns every ur_rtde object: the station's one link to the UR controller.

ur_rtde is a C++ library: a constructor whose port accepts and never answers blocks forever holding
the GIL, and a dropped link can end in a native crash. Here either takes down this child only: the
driver (hal/drivers/ur_link.py) waits for it with timeouts and kills it, and the device server keeps
serving and says why. The child runs three loops:

- the **state loop** (a thread) copies the receive interface into a shared array at the RTDE rate;
- the **io loop** (a thread) sets digital and analog outputs for the gripper through the IO interface;
- the **arm loop** (the main thread) streams motions with ``servoJ``, one sample per cycle, and between
  them kicks the controller's RTDE watchdog and answers dashboard requests. It alone touches the
  control interface and the dashboard client (neither is safe to share between threads).

A motion ends early when the parent sets ``stop``, when the robot's safety system stops it, when the
controller's heartbeat (a shared monotonic time the parent keeps fresh) is older than the watchdog,
or when the link is lost; it is reported as the outcome, never retried.
"""

from __future__ import annotations

import os
import threading
import time
from dataclasses import asdict, dataclass
from multiprocessing.connection import Connection
from multiprocessing.sharedctypes import Synchronized, SynchronizedArray
from multiprocessing.synchronize import Event
from typing import Any

import numpy as np
from numpy.typing import NDArray

# ----------------------------------------------------------------------- the shared state array
SEQ, WALL, STAMP = 0, 1, 2
Q = slice(3, 9)
QD = slice(9, 15)
TCP_FORCE = slice(15, 21)
ROBOT_MODE, SAFETY_MODE, SAFETY_BITS, RUNTIME_STATE, ROBOT_STATUS = 21, 22, 23, 24, 25
DIGITAL_OUT, ANALOG_OUT0, ANALOG_OUT1, CONNECTED, DIGITAL_IN = 26, 27, 28, 29, 30
STATE_SIZE = 31

# UR's numbering (RTDE guide): safety_mode, robot_mode, and the status bits the driver reads.
SAFETY_NORMAL, SAFETY_REDUCED, SAFETY_PROTECTIVE_STOP, SAFETY_RECOVERY = 1, 2, 3, 4
SAFETY_SAFEGUARD_STOP, SAFETY_SYSTEM_EMERGENCY_STOP, SAFETY_ROBOT_EMERGENCY_STOP = 5, 6, 7
SAFETY_VIOLATION, SAFETY_FAULT = 8, 9
ROBOT_MODE_IDLE, ROBOT_MODE_RUNNING = 5, 7
ROBOT_STATUS_PROGRAM_RUNNING = 1 << 1


_SILENCE_S = 0.5
"""A robot clock that has not moved for this long means the link is gone (RTDE sends at 125-500 Hz)."""
_DASHBOARD_CALLS = frozenset({"unlockProtectiveStop", "powerOn", "brakeRelease"})
"""What a reset may ask of the dashboard server; nothing else is passed through."""


@dataclass(frozen=True)
class WorkerOptions:
    """What the child needs; plain values, pickled across the spawn."""

    host: str
    rtde_frequency_hz: float
    servo_lookahead_s: float
    servo_gain: float
    watchdog_s: float
    stop_deceleration: float
    settle_tolerance_rad: float
    settle_timeout_s: float


@dataclass(frozen=True)
class Motion:
    """A checked trajectory, sampled at the servo period (rows of six joint positions)."""

    q: NDArray[np.float64]
    period_s: float


def run(options: WorkerOptions, state: SynchronizedArray[float], heartbeat: Synchronized[float], stop: Event,
        arm_conn: Connection, io_conn: Connection) -> None:
    """The child's entry point: connect, report, then serve until the parent says close or the link dies."""
    try:
        link = _Link(options)
    except Exception as exc:  # ur_rtde raises RuntimeError; anything else is reported alike
        arm_conn.send(("failed", f"{type(exc).__name__}: {exc}"))
        return
    arm_conn.send(("ready", link.identity()))
    state_loop = threading.Thread(target=link.state_loop, args=(state,), name="ur-state", daemon=True)
    io_loop = threading.Thread(target=link.io_loop, args=(io_conn,), name="ur-io", daemon=True)
    state_loop.start()
    io_loop.start()
    try:
        link.arm_loop(arm_conn, state, heartbeat, stop)
    finally:
        link.close()
        arm_conn.close()
        io_conn.close()
        os._exit(0)  # not the interpreter's exit: ur_rtde's destructors would disconnect again, slowly


class _Link:
    def __init__(self, options: WorkerOptions) -> None:
        import dashboard_client
        import rtde_control
        import rtde_io
        import rtde_receive

        self.options = options
        self.receive = rtde_receive.RTDEReceiveInterface(options.host, options.rtde_frequency_hz)
        self.io = rtde_io.RTDEIOInterface(options.host)
        self.dashboard = dashboard_client.DashboardClient(options.host)
        self.dashboard.connect()
        self.control = rtde_control.RTDEControlInterface(options.host, options.rtde_frequency_hz)
        self.control.setWatchdog(1.0 / options.watchdog_s)  # min frequency: at most watchdog_s between kicks
        self.running = True
        self.lost: str | None = None

    def identity(self) -> dict[str, str]:
        return {"serial": self.dashboard.getSerialNumber().strip(), "model": self.dashboard.getRobotModel().strip(),
                "software": self.dashboard.polyscopeVersion().strip()}

    # ---------------------------------------------------------------- state loop

    def state_loop(self, state: SynchronizedArray[float]) -> None:
        r = self.receive
        period = 1.0 / self.options.rtde_frequency_hz
        seq = 0
        next_t = time.monotonic()
        last_stamp, last_new = -1.0, time.time()
        while self.running:
            row = [0.0] * STATE_SIZE
            try:
                connected = r.isConnected()
                row[STAMP] = r.getTimestamp()
                row[Q] = r.getActualQ()
                row[QD] = r.getActualQd()
                row[TCP_FORCE] = r.getActualTCPForce()
                row[ROBOT_MODE] = r.getRobotMode()
                row[SAFETY_MODE] = r.getSafetyMode()
                row[SAFETY_BITS] = r.getSafetyStatusBits()
                row[RUNTIME_STATE] = r.getRuntimeState()
                row[ROBOT_STATUS] = r.getRobotStatus()
                row[DIGITAL_OUT] = r.getActualDigitalOutputBits()
                row[ANALOG_OUT0] = r.getStandardAnalogOutput0()
                row[ANALOG_OUT1] = r.getStandardAnalogOutput1()
                row[DIGITAL_IN] = r.getActualDigitalInputBits()
            except RuntimeError as exc:
                self.lost = f"reading the robot state failed: {exc}"
                connected = False
            now = time.time()
            if row[STAMP] < last_stamp:  # ur_rtde reconnects by itself: to a controller that restarted, or another
                self.lost = f"the robot's clock went back from {last_stamp:.3f} s to {row[STAMP]:.3f} s: it restarted"
                connected = False
            elif row[STAMP] != last_stamp:
                last_stamp, last_new = row[STAMP], now
            elif now - last_new > _SILENCE_S:  # ur_rtde keeps answering with the last values when the robot is gone
                self.lost = f"no new state from the robot for {now - last_new:.1f} s"
                connected = False
            if not connected:
                self.lost = self.lost or "the RTDE link to the robot was lost"
                with state.get_lock():
                    state[CONNECTED] = 0.0
                return
            seq += 1
            row[SEQ], row[WALL], row[CONNECTED] = float(seq), last_new, 1.0
            with state.get_lock():
                state[:] = row
            next_t += period
            delay = next_t - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            elif delay < -period:
                next_t = time.monotonic()

    # ---------------------------------------------------------------- io loop

    def io_loop(self, conn: Connection) -> None:
        setters = {"standard_digital": self.io.setStandardDigitalOut, "tool_digital": self.io.setToolDigitalOut,
                   "analog_voltage": self.io.setAnalogOutputVoltage}
        while self.running:
            if not conn.poll(0.1):
                continue
            try:
                kind, index, value = conn.recv()
                ok = bool(setters[kind](index, value))
                conn.send(("ok", None) if ok else ("refused", f"the controller refused setting {kind} {index}"))
            except (EOFError, OSError):
                return
            except Exception as exc:
                conn.send(("refused", f"{type(exc).__name__}: {exc}"))

    # ---------------------------------------------------------------- arm loop

    def arm_loop(self, conn: Connection, state: SynchronizedArray[float], heartbeat: Synchronized[float],
                 stop: Event) -> None:
        kick_period = self.options.watchdog_s / 4
        while self.lost is None:
            self._kick()
            try:
                if not conn.poll(kick_period):
                    continue
                request, argument = conn.recv()
            except (EOFError, OSError):
                return  # the parent is gone: stop kicking, the controller's watchdog stops the program
            if request == "close":
                conn.send(("closed", None))
                return
            try:
                reply = self._handle(request, argument, state, heartbeat, stop)
            except RuntimeError as exc:  # what ur_rtde raises when its connection broke: the link is over
                self.lost = f"ur_rtde: {exc}"
                break
            conn.send(reply)
        try:
            conn.send(("lost", self.lost))
        except (EOFError, OSError):
            pass

    def _handle(self, request: str, argument: Any, state: SynchronizedArray[float], heartbeat: Synchronized[float],
                stop: Event) -> tuple[str, Any]:
        if request == "execute":
            return self._execute(argument, state, heartbeat, stop)
        if request == "dashboard":
            if argument not in _DASHBOARD_CALLS:
                return "refused", f"dashboard call {argument!r} is not one the driver makes"
            answer = getattr(self.dashboard, argument)()
            if argument == "unlockProtectiveStop":
                self.dashboard.closeSafetyPopup()
            return ("ok", None) if answer is None or answer is True else ("refused", f"the dashboard answered {answer!r}")
        if request == "restart_script":
            ok = self.control.reuploadScript()
            return ("ok", None) if ok is None or ok else ("refused", "the control script could not be restarted")
        if request == "identity":
            return "ok", self.identity()
        if request == "options":
            return "ok", asdict(self.options)
        return "refused", f"unknown request {request!r}"

    def _kick(self) -> None:
        try:
            self.control.kickWatchdog()
        except RuntimeError as exc:
            self.lost = f"kicking the controller's watchdog failed: {exc}"

    def _execute(self, motion: Motion, state: SynchronizedArray[float], heartbeat: Synchronized[float],
                 stop: Event) -> tuple[str, Any]:
        """Stream ``motion`` with servoJ; the outcome, for how long it ran and the contact force it felt.

        ``peak_force_n``: the largest change of the TCP force (``actual_TCP_force``, its force part) from
        what the flange felt when the motion began, over every cycle of the motion: what a push felt.
        """
        o, c = self.options, self.control
        force = _PeakForce(state)
        if not c.isProgramRunning():
            return "fault", "the control script is not running on the robot (stopped by a protective stop, " \
                            "the watchdog or the pendant); reset the arm"
        heartbeat.value = time.monotonic()  # the execute itself is the controller's latest sign of life
        period = motion.period_s
        start = time.monotonic()
        outcome, detail = "completed", ""
        k = 0
        for k, q in enumerate(motion.q):
            cause = self._cut(state, heartbeat, stop)
            if cause is not None:
                outcome, detail = cause
                break
            if not c.servoJ(q.tolist(), 0.0, 0.0, period, o.servo_lookahead_s, o.servo_gain):
                outcome, detail = self._refused(state, heartbeat, stop, period)
                break
            self._kick_if_alive(heartbeat)
            force.sample()
            delay = start + (k + 1) * period - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        if outcome == "completed":  # hold the last target until the robot is there (servoj lags by the lookahead)
            final = motion.q[-1]
            settle_by = time.monotonic() + o.settle_timeout_s
            while True:
                cause = self._cut(state, heartbeat, stop)
                if cause is not None:
                    outcome, detail = cause
                    break
                with state.get_lock():
                    q_now = np.array(state[Q])
                if np.max(np.abs(q_now - final)) <= o.settle_tolerance_rad:
                    break
                if time.monotonic() > settle_by:
                    outcome = "fault"
                    detail = (f"the robot did not reach the trajectory's end within {o.settle_timeout_s} s "
                              f"(off by {np.max(np.abs(q_now - final)):.4f} rad)")
                    break
                if not c.servoJ(final.tolist(), 0.0, 0.0, period, o.servo_lookahead_s, o.servo_gain):
                    outcome, detail = self._refused(state, heartbeat, stop, period)
                    break
                self._kick_if_alive(heartbeat)
                force.sample()
                time.sleep(period)
        if outcome not in ("protective_stop", "emergency_stop", "lost"):
            c.servoStop(o.stop_deceleration)
        return outcome, {"detail": detail, "ran_s": time.monotonic() - start, "samples": k,
                         "peak_force_n": force.peak}

    def _refused(self, state: SynchronizedArray[float], heartbeat: Synchronized[float], stop: Event,
                 period: float) -> tuple[str, str]:
        """Why the robot refused a servoJ: what its state says a few cycles later (it lags the refusal)."""
        time.sleep(5 * period)
        return self._cut(state, heartbeat, stop) or ("fault", "the robot refused servoJ: its control script "
                                                              "does not take commands")

    def _kick_if_alive(self, heartbeat: Synchronized[float]) -> None:
        if time.monotonic() - heartbeat.value <= self.options.watchdog_s:
            self.control.kickWatchdog()

    def _cut(self, state: SynchronizedArray[float], heartbeat: Synchronized[float],
             stop: Event) -> tuple[str, str] | None:
        """Why the motion must end now, or None."""
        if stop.is_set():
            return "stopped", "stopped on request"
        if self.lost is not None:
            return "lost", self.lost
        with state.get_lock():
            safety, robot_status = int(state[SAFETY_MODE]), int(state[ROBOT_STATUS])
        if safety in (SAFETY_SYSTEM_EMERGENCY_STOP, SAFETY_ROBOT_EMERGENCY_STOP):
            return "emergency_stop", "the robot reports an emergency stop"
        if safety in (SAFETY_PROTECTIVE_STOP, SAFETY_SAFEGUARD_STOP):
            return "protective_stop", f"the robot reports a {'protective' if safety == 3 else 'safeguard'} stop"
        if safety in (SAFETY_VIOLATION, SAFETY_FAULT, SAFETY_RECOVERY):
            return "fault", f"the robot's safety system is in mode {safety} (violation, fault or recovery)"
        if not robot_status & ROBOT_STATUS_PROGRAM_RUNNING:
            return "fault", "the control script stopped on the robot"
        age = time.monotonic() - heartbeat.value
        if age > self.options.watchdog_s:
            return "watchdog", f"no controller heartbeat for {age:.3f} s (watchdog {self.options.watchdog_s} s)"
        return None

    def close(self) -> None:
        """Stop the control script on the robot; the process then ends, which closes every socket.

        ur_rtde's ``disconnect`` sleeps 0.5 s per interface; the robot sees the same closed connections.
        """
        self.running = False
        try:
            self.control.stopScript()
        except RuntimeError:
            pass


class _PeakForce:
    """The largest change of the TCP force (N) from the motion's first sample, read from the state row."""

    def __init__(self, state: SynchronizedArray[float]) -> None:
        self._state = state
        self._start = self._force()
        self.peak = 0.0

    def _force(self) -> np.ndarray:
        with self._state.get_lock():
            return np.array(self._state[TCP_FORCE][:3], dtype=float)

    def sample(self) -> None:
        change = float(np.linalg.norm(self._force() - self._start))
        if np.isfinite(change):
            self.peak = max(self.peak, change)
