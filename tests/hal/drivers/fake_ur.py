"""A fake UR e-Series controller (UR5e, PolyScope 5.15) that the real ur_rtde 1.6.5 clients talk to.

Why: the UR5e arm driver is tested against the library it uses in production, over the wire protocols
that library speaks, without a robot or URSim. Nothing of ours is mocked; only the controller is faked.

What it models
    * RTDE protocol 2 on 30004 (big-endian frames: uint16 size, uint8 type): request protocol version
      ``V``, controller version ``v`` (5.15.0), text messages ``M`` (read, ignored), output setup ``O``
      (frequency + names; reply recipe id + types, ``NOT_FOUND`` and recipe id 0 for unknown names), input
      setup ``I`` (reply recipe id + types; ``IN_USE`` when another connection already writes a field, as
      the controller does; the ids count from 1 on each connection), start ``S``, pause ``P``, data ``U``
      both ways. Every connection has its own recipes; outputs stream at the requested frequency, capped at
      ``--rtde-hz``. Input data counts whether or not the connection sent ``S`` (RTDEIOInterface never
      does). Input registers keep their values after the writer disconnects, as on the controller.
    * The arm: 6 joints from ``--initial-q``, joint-space motion only, 3.14 rad/s per joint at most, no
      acceleration ramps (stops halt at once), TCP pose from the UR5e's nominal DH parameters, TCP force
      and raw wrench from a wrench the test sets. Robot mode RUNNING, safety NORMAL at start. Outputs:
      actual_digital_output_bits 0-7 standard, 8-15 configurable, 16-17 tool; standard_analog_output0/1
      in physical units (ratio x 10 V in the voltage domain, 4 mA + ratio x 16 mA, in A, in the current
      domain: an assumption from the hardware's ranges, not checked on a controller).
    * Safety: protective stop (safety mode 3, status bits 2 and 10, the program stops, the arm freezes,
      cleared by the dashboard's ``unlock protective stop``); emergency stop (safety mode 7, status bits 6,
      7 and 10, the arm powers off, the program stops; releasing it gives safety NORMAL with the arm still
      POWER_OFF: ``power on`` then ``brake release`` bring it back to RUNNING). The controller's rule that
      a protective stop cannot be unlocked in its first 5 s is not modelled.
    * URScript on 30001, 30002 and 30003: the text is cut into programs (``def``/``sec`` ... ``end`` at
      column 0, any other line a program of its own) and kept (count, first line). A ``def`` program
      replaces the running one; a ``sec`` program runs beside it. The fake has NO URScript interpreter: a
      program that defines ``rtde_cmd()`` (ur_rtde's control script) is emulated, the main loop's register
      handshake below; any other program is taken as ended at once. Programs start only while the robot
      is RUNNING with safety NORMAL.
    * Dashboard on 29999: the banner, the commands ur_rtde's DashboardClient sends (replies as the
      Dashboard Server words them; the refusals of ``unlock protective stop`` are the fake's own wording)
      and ``could not understand: '...'`` for the rest.
    * ``--mute``: every port accepts connections and never answers (a host whose ports accept and hang).
      ur_rtde's constructors then block; a connected client's reads time out after 2.5 s.

The test control socket (an ephemeral port on the same host, JSON lines, each answered with an object that
has "ok"): {"cmd": "status"} (see Controller.status, plus "clients" and "connections_total" per port),
"protective_stop", {"cmd": "emergency_stop", "pressed": bool}, {"cmd": "set_wrench", "wrench": [6]},
"drop_clients" (resets every UR-port connection; the program goes on), {"cmd": "mute", "on": bool}.

What it does not model: primary/secondary/realtime state streams (30001-30003 send nothing), URScript,
Cartesian motion and kinematics commands, force mode, the speed slider's effect on motion, e-Series
three-position enabling, operational modes, and program files (``load``/``play`` of a .urp).

Facts found in ur_rtde 1.6.5 (its embedded control script and the 1.5.8 sources, checked against the
installed library by connecting to this fake)
    * RTDEReceiveInterface, RTDEIOInterface and RTDEControlInterface each open their own RTDE connection
      and coexist: the control interface writes input_int_register_0-7, input_double_register_0-17 and
      external_force_torque; the IO interface input_int_register_18-23, input_double_register_18-22 and the
      mask/value pairs of the digital, tool and analog outputs and the speed slider (16 recipes, never
      ``S``). A second control interface gets ``IN_USE`` and its constructor raises. With
      FLAG_UPPER_RANGE_REGISTERS every register index is +24: the fake reads the offset from the script.
      The Python ScriptClient binding defaults to port 30003 in 1.6.5 (30002 in 1.5.8).
    * RTDEControlInterface: dashboard first (PolyscopeVersion; for 5.6+ ``get serial number`` and, for a
      host other than localhost/127.0.0.1, ``is in remote control`` must answer ``true``), then RTDE (outputs
      timestamp, robot_status_bits, safety_status_bits, runtime_state, output_int_register_0-2,
      output_double_register_0-5; 23 input recipes), then the control script on 30003 unless
      ``runtime_state`` says a program is already playing (then: stopScript, dashboard ``stop``, upload).
      It waits up to 5 s for ``runtime_state`` == PLAYING (2), else raises "Failed to start control
      script"; that is what a protective or emergency stop left in place gives.
    * The handshake: input_int_register_0 carries the command id, input_double_register_0.. the
      arguments, input_int_register_1 the async flag. Each cycle the script reads the id: 0 means idle
      (register 0 of the outputs := 1, ready); a realtime id (servoJ 11, speedJ 9, ...) is processed and
      ready is signalled again; any other id is processed once and output_int_register_0 := 2 (done) when
      process_cmd returns (a synchronous moveJ returns when the arm arrives). The client waits for 1
      before sending, for 2 after, then writes 0. output_int_register_2 is the async progress word.
    * Ids: moveJ 1, servoJ 11, servoStop 16, triggerProtectiveStop 31, stopJ 34, setWatchdog 35,
      stopScript 255; kickWatchdog writes 0 to input_int_register_0 (its own recipe). setWatchdog makes the
      script call rtde_set_watchdog("input_int_register_0", min_frequency, "stop"): if that field is not
      written for 1/min_frequency s the program stops. Commands not emulated here stop the program, as a
      URScript runtime error does; ur_rtde then returns False for them and for every later command.
    * triggerProtectiveStop returns False (the stop comes before "done"); commands during a protective
      stop return False at once (runtime_state STOPPED); reuploadScript returns before the program runs.
    * RTDEReceiveInterface.disconnect and RTDEControlInterface.disconnect sleep 0.5 s each; disconnecting
      the control interface leaves the control script running on the controller.
"""

from __future__ import annotations

import argparse
import ipaddress
import json
import math
import queue
import re
import selectors
import signal
import socket
import struct
import sys
import threading
import time
from collections import Counter
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

RTDE_PORT = 30004
DASHBOARD_PORT = 29999
SCRIPT_PORTS = (30001, 30002, 30003)
CONTROLLER_VERSION = (5, 15, 0, 11013)
POLYSCOPE_VERSION = "URSoftware 5.15.0.11013 (Jan 23 2024)"
ROBOT_MODEL = "UR5"
DEFAULT_SERIAL = "20235500001"
INITIAL_Q = (0.0, -1.57, 1.57, -1.57, -1.57, 0.0)
JOINT_SPEED_LIMIT = 3.14
LOOPBACK = ipaddress.ip_network("127.0.0.0/8")

POWER_OFF, IDLE, RUNNING = 3, 5, 7
ROBOT_MODE_NAMES = {POWER_OFF: "POWER_OFF", IDLE: "IDLE", RUNNING: "RUNNING"}
JOINT_MODES = {POWER_OFF: 239, IDLE: 255, RUNNING: 253}
NORMAL, PROTECTIVE_STOP, ROBOT_EMERGENCY_STOP = 1, 3, 7
SAFETY_MODE_NAMES = {NORMAL: "NORMAL", PROTECTIVE_STOP: "PROTECTIVE_STOP", ROBOT_EMERGENCY_STOP: "ROBOT_EMERGENCY_STOP"}
SAFETY_STATUS_BITS = {NORMAL: 1 << 0, PROTECTIVE_STOP: 1 << 2 | 1 << 10,
                      ROBOT_EMERGENCY_STOP: 1 << 6 | 1 << 7 | 1 << 10}
"""safety_status_bits: 0 normal, 2 protective stop, 6 robot e-stop, 7 emergency stopped, 10 stopped by safety."""
STOPPED, PLAYING, PAUSED = 1, 2, 4
RUNTIME_NAMES = {STOPPED: "STOPPED", PLAYING: "PLAYING", PAUSED: "PAUSED"}

CMD_MOVEJ, CMD_SERVOJ, CMD_SERVO_STOP, CMD_PROTECTIVE_STOP = 1, 11, 16, 31
CMD_STOPJ, CMD_SET_WATCHDOG, CMD_STOP_SCRIPT = 34, 35, 255
COMMAND_NAMES = {CMD_MOVEJ: "moveJ", CMD_SERVOJ: "servoJ", CMD_SERVO_STOP: "servoStop",
                 CMD_PROTECTIVE_STOP: "triggerProtectiveStop", CMD_STOPJ: "stopJ",
                 CMD_SET_WATCHDOG: "setWatchdog", CMD_STOP_SCRIPT: "stopScript"}
REALTIME_COMMANDS = frozenset({6, 9, 10, 11, 24, 25, 26, 27, 38, 58, 66, 67, 68, 69, 70, 71})
READY_FOR_COMMAND, DONE_WITH_COMMAND = 1, 2


def command_name(cmd: int) -> str:
    """The ur_rtde call behind a control-script command id, as the status counts it."""
    return COMMAND_NAMES.get(cmd, f"command_{cmd}")


MSG_PROTOCOL, MSG_VERSION, MSG_DATA = ord("V"), ord("v"), ord("U")
MSG_SETUP_OUTPUTS, MSG_SETUP_INPUTS, MSG_START, MSG_PAUSE = ord("O"), ord("I"), ord("S"), ord("P")
HEADER = struct.Struct(">HB")
FORMATS = {"BOOL": "?", "UINT8": "B", "INT32": "i", "UINT32": "I", "UINT64": "Q", "DOUBLE": "d",
           "VECTOR3D": "3d", "VECTOR6D": "6d", "VECTOR6INT32": "6i"}
OUTBOX_LIMIT = 1000
"""Frames queued for one connection at most: a client that stops reading loses frames, the controller goes on."""

Joints = tuple[float, ...]
ZERO6: Joints = (0.0,) * 6


# ---------------------------------------------------------------------------------------- the arm


@dataclass
class Robot:
    """What the controller reports about the arm; every field is guarded by the controller's lock."""

    q: Joints
    qd: Joints = ZERO6
    tcp_pose: Joints = ZERO6
    wrench: Joints = ZERO6
    clock: float = 0.0
    robot_mode: int = RUNNING
    safety_mode: int = NORMAL
    estop_pressed: bool = False
    runtime_state: int = STOPPED
    digital_outputs: int = 0
    analog_outputs: list[float] = field(default_factory=lambda: [0.0, 0.0])
    analog_voltage: list[bool] = field(default_factory=lambda: [False, False])
    speed_fraction: float = 1.0
    out_int: list[int] = field(default_factory=lambda: [0] * 48)
    out_double: list[float] = field(default_factory=lambda: [0.0] * 48)

    @property
    def robot_status_bits(self) -> int:
        """Bit 0 power on, bit 1 program running."""
        return int(self.robot_mode in (IDLE, RUNNING)) | int(self.runtime_state == PLAYING) << 1


_DH_D = (0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996)
_DH_A = (0.0, -0.425, -0.3922, 0.0, 0.0, 0.0)
_DH_ALPHA = (math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0)


def tcp_pose(q: Joints) -> Joints:
    """The UR5e's flange pose in the base frame (x, y, z, rotation vector) from its nominal DH parameters."""
    t = np.eye(4)
    for qi, d, a, alpha in zip(q, _DH_D, _DH_A, _DH_ALPHA, strict=True):
        ct, st, ca, sa = math.cos(qi), math.sin(qi), math.cos(alpha), math.sin(alpha)
        t = t @ np.array([[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st],
                          [0.0, sa, ca, d], [0.0, 0.0, 0.0, 1.0]])
    r = t[:3, :3]
    angle = math.acos(max(-1.0, min(1.0, (float(np.trace(r)) - 1.0) / 2.0)))
    if angle < 1e-9:
        axis = np.zeros(3)
    elif math.pi - angle < 1e-6:
        axis = np.sqrt(np.maximum((np.diag(r) + 1.0) / 2.0, 0.0))
        k = int(np.argmax(axis))
        axis = np.array([axis[i] if i == k else math.copysign(axis[i], r[k, i]) for i in range(3)])
    else:
        axis = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]]) / (2.0 * math.sin(angle))
    return tuple(float(x) for x in (*t[:3, 3], *(axis * angle)))


# ----------------------------------------------------------------------------------- RTDE fields

Getter = Callable[[Robot], tuple[Any, ...]]


def _constant(*values: float) -> Getter:
    return lambda r: values


_ZERO6_GETTER = _constant(*ZERO6)
OUTPUTS: dict[str, tuple[str, Getter]] = {
    "timestamp": ("DOUBLE", lambda r: (r.clock,)),
    "target_q": ("VECTOR6D", lambda r: r.q),
    "target_qd": ("VECTOR6D", lambda r: r.qd),
    "target_qdd": ("VECTOR6D", _ZERO6_GETTER),
    "target_current": ("VECTOR6D", _ZERO6_GETTER),
    "target_moment": ("VECTOR6D", _ZERO6_GETTER),
    "actual_q": ("VECTOR6D", lambda r: r.q),
    "actual_qd": ("VECTOR6D", lambda r: r.qd),
    "actual_current": ("VECTOR6D", _ZERO6_GETTER),
    "actual_current_window": ("VECTOR6D", _ZERO6_GETTER),
    "actual_current_as_torque": ("VECTOR6D", _ZERO6_GETTER),
    "joint_control_output": ("VECTOR6D", _ZERO6_GETTER),
    "actual_TCP_pose": ("VECTOR6D", lambda r: r.tcp_pose),
    "actual_TCP_speed": ("VECTOR6D", _ZERO6_GETTER),
    "actual_TCP_force": ("VECTOR6D", lambda r: r.wrench),
    "target_TCP_pose": ("VECTOR6D", lambda r: r.tcp_pose),
    "target_TCP_speed": ("VECTOR6D", _ZERO6_GETTER),
    "actual_digital_input_bits": ("UINT64", _constant(0)),
    "joint_temperatures": ("VECTOR6D", _constant(*(30.0,) * 6)),
    "actual_execution_time": ("DOUBLE", _constant(0.3)),
    "robot_mode": ("INT32", lambda r: (r.robot_mode,)),
    "joint_mode": ("VECTOR6INT32", lambda r: (JOINT_MODES[r.robot_mode],) * 6),
    "safety_mode": ("INT32", lambda r: (r.safety_mode,)),
    "safety_status": ("INT32", lambda r: (r.safety_mode,)),
    "actual_tool_accelerometer": ("VECTOR3D", _constant(0.0, 0.0, 9.81)),
    "speed_scaling": ("DOUBLE", lambda r: (r.speed_fraction,)),
    "target_speed_fraction": ("DOUBLE", lambda r: (r.speed_fraction,)),
    "actual_momentum": ("DOUBLE", _constant(0.0)),
    "actual_main_voltage": ("DOUBLE", _constant(48.0)),
    "actual_robot_voltage": ("DOUBLE", lambda r: (48.0 if r.robot_mode != POWER_OFF else 0.0,)),
    "actual_robot_current": ("DOUBLE", _constant(0.0)),
    "actual_joint_voltage": ("VECTOR6D", lambda r: (48.0 if r.robot_mode != POWER_OFF else 0.0,) * 6),
    "actual_digital_output_bits": ("UINT64", lambda r: (r.digital_outputs,)),
    "runtime_state": ("UINT32", lambda r: (r.runtime_state,)),
    "elbow_position": ("VECTOR3D", _constant(0.0, 0.0, 0.0)),
    "elbow_velocity": ("VECTOR3D", _constant(0.0, 0.0, 0.0)),
    "robot_status_bits": ("UINT32", lambda r: (r.robot_status_bits,)),
    "safety_status_bits": ("UINT32", lambda r: (SAFETY_STATUS_BITS[r.safety_mode],)),
    "analog_io_types": ("UINT32", lambda r: (r.analog_voltage[0] << 2 | r.analog_voltage[1] << 3,)),
    "standard_analog_input0": ("DOUBLE", _constant(0.0)),
    "standard_analog_input1": ("DOUBLE", _constant(0.0)),
    "standard_analog_output0": ("DOUBLE", lambda r: (r.analog_outputs[0],)),
    "standard_analog_output1": ("DOUBLE", lambda r: (r.analog_outputs[1],)),
    "io_current": ("DOUBLE", _constant(0.0)),
    "output_bit_registers0_to_31": ("UINT32", _constant(0)),
    "output_bit_registers32_to_63": ("UINT32", _constant(0)),
    "ft_raw_wrench": ("VECTOR6D", lambda r: r.wrench),
    "payload": ("DOUBLE", _constant(0.0)),
    "payload_cog": ("VECTOR3D", _constant(0.0, 0.0, 0.0)),
    "payload_inertia": ("VECTOR6D", _ZERO6_GETTER),
    "script_control_line": ("UINT32", _constant(0)),
}


def _register(registers: Callable[[Robot], list[int] | list[float]], index: int) -> Getter:
    return lambda r: (registers(r)[index],)


for _i in range(48):
    OUTPUTS[f"output_int_register_{_i}"] = ("INT32", _register(lambda r: r.out_int, _i))
    OUTPUTS[f"output_double_register_{_i}"] = ("DOUBLE", _register(lambda r: r.out_double, _i))

INPUTS: dict[str, str] = {
    "speed_slider_mask": "UINT32", "speed_slider_fraction": "DOUBLE",
    "standard_digital_output_mask": "UINT8", "standard_digital_output": "UINT8",
    "configurable_digital_output_mask": "UINT8", "configurable_digital_output": "UINT8",
    "tool_digital_output_mask": "UINT8", "tool_digital_output": "UINT8",
    "standard_analog_output_mask": "UINT8", "standard_analog_output_type": "UINT8",
    "standard_analog_output_0": "DOUBLE", "standard_analog_output_1": "DOUBLE",
    "external_force_torque": "VECTOR6D",
    "input_bit_registers0_to_31": "UINT32", "input_bit_registers32_to_63": "UINT32",
}
for _i in range(48):
    INPUTS[f"input_int_register_{_i}"] = "INT32"
    INPUTS[f"input_double_register_{_i}"] = "DOUBLE"

DIGITAL_OUTPUT_GROUPS = (("standard_digital_output", 0, 0xFF), ("configurable_digital_output", 8, 0xFF),
                         ("tool_digital_output", 16, 0b11))
"""(input field, first bit in actual_digital_output_bits, valid mask bits): how mask/value pairs land."""


def _width(rtde_type: str) -> int:
    return int(FORMATS[rtde_type][:-1] or 1)


# ------------------------------------------------------------------------- the control script


@dataclass
class Move:
    """A joint-space move under way: linear from ``start`` to ``goal`` in ``duration`` seconds."""

    start: Joints
    goal: Joints
    duration: float
    asynchronous: bool
    elapsed: float = 0.0


@dataclass
class ControlScript:
    """ur_rtde's control script as it runs: the state of its main loop's register handshake."""

    reg_offset: int
    executing: bool = False
    blocked: bool = False
    """process_cmd has not returned: a synchronous moveJ is under way and the main loop reads nothing."""
    async_writes: int = 0
    async_op: int = 0


@dataclass
class Watchdog:
    """rtde_set_watchdog(field, min_frequency, "stop") as the control script arms it."""

    field: str
    min_frequency: float
    armed_at: float


_REG_OFFSET = re.compile(r"reg_offset_int\s*=\s*(?:#[^\n]*\n)?\s*(\d+)")
_DEF_NAME = re.compile(r"(?:def|sec)\s+(\w+)")


class Controller:
    """The controller's state and behaviour; sessions call it with ``lock`` held."""

    def __init__(self, *, serial: str, initial_q: Joints, muted: bool) -> None:
        self.lock = threading.RLock()
        self.serial = serial
        self.muted = muted
        self.robot = Robot(q=initial_q, tcp_pose=tcp_pose(initial_q))
        self.inputs: dict[str, Any] = {}
        self.input_stamps: dict[str, float] = {}
        self.owners: dict[str, int] = {}
        self.script: ControlScript | None = None
        self.program_name: str | None = None
        self.program_error: str | None = None
        self.servo_target: Joints | None = None
        self.move: Move | None = None
        self.watchdog: Watchdog | None = None
        self.watchdog_fired = False
        self.command_offset = 0
        self.commands: Counter[str] = Counter()
        self.scripts: list[str] = []
        self.now = time.monotonic()
        self._t0 = self.now

    # ------------------------------------------------------------------ the cycle

    def tick(self, now: float, dt: float) -> None:
        """One controller cycle: the watchdog, the control script's main loop, then the arm."""
        self.now = now
        self.robot.clock = now - self._t0
        if self.script is not None and self.robot.runtime_state == PLAYING:
            self._check_watchdog()
            if self.script is not None:
                self._script_step(self.script)
        self._integrate(dt if self.robot.runtime_state == PLAYING else 0.0)

    def _check_watchdog(self) -> None:
        w = self.watchdog
        if w is None:
            return
        last = max(self.input_stamps.get(w.field, w.armed_at), w.armed_at)
        if self.now - last > 1.0 / w.min_frequency:
            self.watchdog_fired = True
            self._stop_program(f"RTDE watchdog: {w.field} not written for more than 1/{w.min_frequency:g} s")

    def _script_step(self, s: ControlScript) -> None:
        if s.blocked:
            return
        cmd = int(self.inputs.get(f"input_int_register_{s.reg_offset}", 0))
        if cmd in REALTIME_COMMANDS:
            self._process(s, cmd)
            if self.script is s:
                self._write_int(s, 0, READY_FOR_COMMAND)
        elif cmd == 0:
            s.executing = False
            self._write_int(s, 0, READY_FOR_COMMAND)
        elif not s.executing:
            s.executing = True
            self._process(s, cmd)
            if self.script is s and not s.blocked:
                self._write_int(s, 0, DONE_WITH_COMMAND)

    def _process(self, s: ControlScript, cmd: int) -> None:
        def double(i: int) -> float:
            return float(self.inputs.get(f"input_double_register_{i + s.reg_offset}", 0.0))

        asynchronous = int(self.inputs.get(f"input_int_register_{1 + s.reg_offset}", 0)) == 1
        if cmd == CMD_MOVEJ:
            goal = tuple(double(i) for i in range(6))
            speed = min(max(double(6), 1e-3), JOINT_SPEED_LIMIT)
            self._stop_async_move(s)
            self.servo_target = None
            distance = max(abs(g - q) for g, q in zip(goal, self.robot.q, strict=True))
            self.move = Move(self.robot.q, goal, distance / speed, asynchronous)
            if asynchronous:
                self._write_async(s, 0)
            else:
                s.blocked = True
        elif cmd == CMD_SERVOJ:
            self._stop_async_move(s)
            self.servo_target = tuple(double(i) for i in range(6))
        elif cmd == CMD_SERVO_STOP:
            self._halt()
        elif cmd == CMD_STOPJ:
            self._stop_async_move(s)
            self._halt()
            if asynchronous:
                self._write_async(s, 0)
                self._write_async(s, -1)
        elif cmd == CMD_SET_WATCHDOG:
            if double(0) > 0:
                self.watchdog = Watchdog(f"input_int_register_{s.reg_offset}", double(0), self.now)
            else:
                self._stop_program(f"setWatchdog({double(0)}): rtde_set_watchdog needs a frequency above 0")
        elif cmd == CMD_PROTECTIVE_STOP:
            self.protective_stop()
        elif cmd == CMD_STOP_SCRIPT:
            self._stop_program()
        else:
            self._stop_program(f"{command_name(cmd)} is not emulated by the fake: the control script stopped")

    def _integrate(self, dt: float) -> None:
        r = self.robot
        if dt <= 0.0 or r.robot_mode != RUNNING or r.safety_mode != NORMAL:
            r.qd = ZERO6
            return
        if self.servo_target is not None:
            step = JOINT_SPEED_LIMIT * dt
            new = tuple(q + max(-step, min(step, t - q)) for q, t in zip(r.q, self.servo_target, strict=True))
        elif self.move is not None:
            m = self.move
            m.elapsed += dt
            frac = min(1.0, m.elapsed / m.duration) if m.duration > 0 else 1.0
            new = tuple(a + frac * (b - a) for a, b in zip(m.start, m.goal, strict=True))
            if frac >= 1.0:
                self._finish_move(m)
        else:
            new = r.q
        r.qd = tuple((b - a) / dt for a, b in zip(r.q, new, strict=True))
        if new != r.q:
            r.q = new
            r.tcp_pose = tcp_pose(new)

    def _finish_move(self, m: Move) -> None:
        self.move = None
        s = self.script
        if s is None:
            return
        if m.asynchronous:
            self._write_async(s, -1)
        elif s.blocked:
            s.blocked = False
            self._write_int(s, 0, DONE_WITH_COMMAND)

    def _halt(self) -> None:
        self.move = None
        self.servo_target = None
        self.robot.qd = ZERO6

    def _stop_async_move(self, s: ControlScript) -> None:
        if self.move is not None and self.move.asynchronous:
            self.move = None
            self._write_async(s, -1)

    def _write_int(self, s: ControlScript, register: int, value: int) -> None:
        self.robot.out_int[register + s.reg_offset] = value

    def _write_async(self, s: ControlScript, value: int) -> None:
        """The script's write_async_progress_register: change count, operation id, running bit, progress."""
        s.async_writes = s.async_writes + 1 if s.async_writes < 127 else 0
        if value == 0:
            s.async_op = s.async_op + 1 if s.async_op < 127 else 0
        word = s.async_writes * 65536 + s.async_op * 16777216
        if value >= 0:
            word += min(value, 32767) + 32768
        self._write_int(s, 2, word)

    def _stop_program(self, error: str | None = None) -> None:
        if self.script is not None:
            self.program_error = error
        self.script = None
        self.watchdog = None
        self.robot.runtime_state = STOPPED
        self._halt()

    # ------------------------------------------------------------------ what the network brings

    def claim_inputs(self, owner: int, names: list[str]) -> list[str]:
        """The types of an input recipe (``NOT_FOUND``, ``IN_USE``); the fields become ``owner``'s if all are free."""
        types = [INPUTS.get(n, "NOT_FOUND") if self.owners.get(n, owner) == owner else "IN_USE" for n in names]
        if "NOT_FOUND" not in types and "IN_USE" not in types:
            self.owners.update(dict.fromkeys(names, owner))
        return types

    def release_inputs(self, owner: int) -> None:
        """Frees the fields a closed connection wrote; their values stay, as the controller's registers do."""
        self.owners = {n: o for n, o in self.owners.items() if o != owner}

    def write_inputs(self, values: dict[str, Any]) -> None:
        """An input data package: registers, digital/analog outputs (mask/value pairs), the speed slider."""
        self.inputs.update(values)
        self.input_stamps.update(dict.fromkeys(values, time.monotonic()))
        cmd = values.get(f"input_int_register_{self.command_offset}", 0)
        if cmd:
            self.commands[command_name(cmd)] += 1
        r = self.robot
        for name, shift, valid in DIGITAL_OUTPUT_GROUPS:
            if f"{name}_mask" in values and name in values:
                mask = (values[f"{name}_mask"] & valid) << shift
                r.digital_outputs = r.digital_outputs & ~mask | (values[name] << shift) & mask
        if "standard_analog_output_mask" in values:
            for i in (0, 1):
                if values["standard_analog_output_mask"] >> i & 1:
                    r.analog_voltage[i] = bool(values.get("standard_analog_output_type", 0) >> i & 1)
                    ratio = float(values.get(f"standard_analog_output_{i}", 0.0))
                    r.analog_outputs[i] = ratio * 10.0 if r.analog_voltage[i] else 0.004 + ratio * 0.016
        if values.get("speed_slider_mask", 0) & 1 and "speed_slider_fraction" in values:
            r.speed_fraction = max(0.0, min(1.0, float(values["speed_slider_fraction"])))

    def run_program(self, text: str) -> None:
        """A URScript program arrived on a script port: keep it, and run it as far as the fake can."""
        first_line = text.split("\n", 1)[0]
        self.scripts.append(first_line)
        if first_line.startswith("sec "):
            return
        self._stop_program()
        match = _DEF_NAME.match(first_line)
        self.program_name = match.group(1) if match else "<unnamed>"
        self.program_error = None
        if "def rtde_cmd():" not in text:
            return
        if self.robot.robot_mode != RUNNING or self.robot.safety_mode != NORMAL:
            self.program_error = "the program could not start: the robot is not running with safety NORMAL"
            return
        offset = _REG_OFFSET.search(text)
        self.script = ControlScript(int(offset.group(1)) if offset else 0)
        self.command_offset = self.script.reg_offset
        self.robot.runtime_state = PLAYING
        self._write_async(self.script, -1)
        self._write_int(self.script, 0, READY_FOR_COMMAND)

    # ------------------------------------------------------------------ faults and the dashboard

    def protective_stop(self) -> None:
        """The arm freezes, safety PROTECTIVE_STOP, the program stops (unless the e-stop already holds)."""
        if self.robot.safety_mode == NORMAL:
            self.robot.safety_mode = PROTECTIVE_STOP
        self._stop_program("protective stop")

    def emergency_stop(self, pressed: bool) -> None:
        """Pressed: the arm powers off, the program stops. Released: safety NORMAL, the arm still powered off."""
        r = self.robot
        r.estop_pressed = pressed
        if pressed:
            r.safety_mode = ROBOT_EMERGENCY_STOP
            r.robot_mode = POWER_OFF
            self._stop_program("emergency stop")
        elif r.safety_mode == ROBOT_EMERGENCY_STOP:
            r.safety_mode = NORMAL

    def dashboard(self, line: str) -> str:
        """The Dashboard Server's reply to one command line."""
        r = self.robot
        command = line.strip()
        key = command.lower()
        program_running = r.runtime_state == PLAYING
        replies: dict[str, Callable[[], str]] = {
            "robotmode": lambda: f"Robotmode: {ROBOT_MODE_NAMES[r.robot_mode]}",
            "safetymode": lambda: f"Safetymode: {SAFETY_MODE_NAMES[r.safety_mode]}",
            "safetystatus": lambda: f"Safetystatus: {SAFETY_MODE_NAMES[r.safety_mode]}",
            "get serial number": lambda: self.serial,
            "get robot model": lambda: ROBOT_MODEL,
            "polyscopeversion": lambda: POLYSCOPE_VERSION,
            "is in remote control": lambda: "true",
            "power on": self._power_on,
            "power off": self._power_off,
            "brake release": self._brake_release,
            "unlock protective stop": self._unlock_protective_stop,
            "close safety popup": lambda: "closing safety popup",
            "close popup": lambda: "closing popup",
            "play": self._play,
            "pause": self._pause,
            "stop": self._stop,
            "programstate": lambda: f"{RUNTIME_NAMES[r.runtime_state]} {self.program_name or '<unnamed>'}",
            "running": lambda: f"Program running: {str(program_running).lower()}",
            "quit": lambda: "Disconnected",
        }
        reply = replies.get(key)
        return reply() if reply is not None else f"could not understand: '{command}'"

    def _power_on(self) -> str:
        if self.robot.robot_mode == POWER_OFF and not self.robot.estop_pressed:
            self.robot.robot_mode = IDLE
        return "Powering on"

    def _power_off(self) -> str:
        self.robot.robot_mode = POWER_OFF
        self._stop_program("powered off")
        return "Powering off"

    def _brake_release(self) -> str:
        if self.robot.robot_mode == IDLE:
            self.robot.robot_mode = RUNNING
        return "Brake releasing"

    def _unlock_protective_stop(self) -> str:
        if self.robot.estop_pressed:
            return "Cannot unlock protective stop: the emergency stop is pressed"
        if self.robot.safety_mode != PROTECTIVE_STOP:
            return "Cannot unlock protective stop: the robot is not protective stopped"
        self.robot.safety_mode = NORMAL
        return "Protective stop releasing"

    def _play(self) -> str:
        if self.robot.runtime_state == PAUSED:
            self.robot.runtime_state = PLAYING
            return "Starting program"
        return "Failed to execute: play"

    def _pause(self) -> str:
        if self.robot.runtime_state == PLAYING:
            self.robot.runtime_state = PAUSED
            return "Pausing program"
        return "Failed to execute: pause"

    def _stop(self) -> str:
        self._stop_program()
        return "Stopped"

    # ------------------------------------------------------------------ what a test asks

    def status(self) -> dict[str, Any]:
        """Everything a test may assert on (see the ``status`` control command)."""
        r = self.robot
        target = self.servo_target if self.servo_target is not None else (self.move.goal if self.move else None)
        return {
            "ok": True,
            "time": r.clock,
            "q": list(r.q),
            "qd": list(r.qd),
            "target": list(target) if target is not None else None,
            "servoing": self.servo_target is not None,
            "program_running": r.runtime_state == PLAYING,
            "runtime_state": r.runtime_state,
            "program": self.program_name,
            "program_error": self.program_error,
            "robot_mode": r.robot_mode,
            "safety_mode": r.safety_mode,
            "safety_status_bits": SAFETY_STATUS_BITS[r.safety_mode],
            "emergency_stop_pressed": r.estop_pressed,
            "digital_output_bits": r.digital_outputs,
            "analog_outputs": list(r.analog_outputs),
            "analog_output_domains": ["voltage" if v else "current" for v in r.analog_voltage],
            "speed_fraction": r.speed_fraction,
            "wrench": list(r.wrench),
            "scripts": {"count": len(self.scripts), "last_first_line": self.scripts[-1] if self.scripts else None},
            "commands": dict(self.commands),
            "watchdog_armed": self.watchdog is not None,
            "watchdog_fired": self.watchdog_fired,
            "muted": self.muted,
        }


# ------------------------------------------------------------------------------------ networking


class Connection:
    """One accepted TCP connection. Its session reads; a writer thread owns every send and the close."""

    def __init__(self, sock: socket.socket, port: int, on_close: Callable[[Connection], None]) -> None:
        self.sock = sock
        self.port = port
        self._on_close = on_close
        self._outbox: queue.Queue[bytes | None] = queue.Queue(maxsize=OUTBOX_LIMIT)
        self._closed = False
        self._close_lock = threading.Lock()
        threading.Thread(target=self._write, name=f"fake-ur-write-{port}", daemon=True).start()

    def send(self, data: bytes) -> None:
        """Queue ``data``; dropped when the client has not read the last OUTBOX_LIMIT frames."""
        if not self._closed:
            try:
                self._outbox.put_nowait(data)
            except queue.Full:
                pass  # a client that stops reading loses frames instead of stalling the controller

    def recv(self) -> bytes:
        """The next bytes from the client; b"" once it or we closed the connection."""
        try:
            return self.sock.recv(65536)
        except OSError:
            return b""

    def finish(self) -> None:
        """Close after what is queued has been sent (the dashboard's ``quit``)."""
        self._outbox.put(None)

    def close(self, *, abrupt: bool = False) -> None:
        """Close now; ``abrupt`` resets the connection (link loss). Safe to call twice, from any thread."""
        with self._close_lock:
            if self._closed:
                return
            self._closed = True
        try:
            if abrupt:
                self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
            self.sock.shutdown(socket.SHUT_RDWR)
        except OSError:
            pass  # the peer went first
        self._on_close(self)

    def _write(self) -> None:
        while True:
            try:
                data = self._outbox.get(timeout=0.2)
            except queue.Empty:
                if self._closed:
                    break
                continue
            if data is None:
                break
            try:
                self.sock.sendall(data)
            except OSError:
                break
        self.close()
        self.sock.close()


@dataclass
class InputRecipe:
    names: list[str]
    types: list[str]
    layout: struct.Struct


class RtdeSession:
    """One RTDE client: its recipes, whether it is started, when its next output package is due."""

    def __init__(self, conn: Connection, controller: Controller, max_hz: float) -> None:
        self.conn = conn
        self.controller = controller
        self.max_hz = max_hz
        self.inputs: dict[int, InputRecipe] = {}
        self.output_layout: struct.Struct | None = None
        self.output_getters: list[Getter] = []
        self.period = 1.0 / max_hz
        self.next_send = 0.0
        self.started = False

    def handle(self, kind: int, payload: bytes) -> None:
        """One client message; the controller's lock is held."""
        if kind == MSG_PROTOCOL:
            (version,) = struct.unpack_from(">H", payload)
            self._reply(kind, struct.pack(">B", int(version == 2)))
        elif kind == MSG_VERSION:
            self._reply(kind, struct.pack(">IIII", *CONTROLLER_VERSION))
        elif kind == MSG_SETUP_OUTPUTS:
            self._setup_outputs(payload)
        elif kind == MSG_SETUP_INPUTS:
            self._setup_inputs(payload)
        elif kind == MSG_START:
            self.started = True
            self.next_send = self.controller.now
            self._reply(kind, b"\x01")
        elif kind == MSG_PAUSE:
            self.started = False
            self._reply(kind, b"\x01")
        elif kind == MSG_DATA and payload and payload[0] in self.inputs:
            self._data(self.inputs[payload[0]], payload[1:])
        # text messages ("M") and anything else: read and ignored, as the controller logs and goes on

    def _setup_outputs(self, payload: bytes) -> None:
        (frequency,) = struct.unpack_from(">d", payload)
        names = [n for n in payload[8:].decode().split(",") if n]
        types = [OUTPUTS[n][0] if n in OUTPUTS else "NOT_FOUND" for n in names]
        recipe_id = 0 if "NOT_FOUND" in types else 1
        if recipe_id:
            hz = min(frequency, self.max_hz) if frequency > 0 else self.max_hz
            self.period = 1.0 / hz
            self.output_layout = struct.Struct(">HBB" + "".join(FORMATS[t] for t in types))
            self.output_getters = [OUTPUTS[n][1] for n in names]
        self._reply(MSG_SETUP_OUTPUTS, bytes([recipe_id]) + ",".join(types).encode())

    def _setup_inputs(self, payload: bytes) -> None:
        names = [n for n in payload.decode().split(",") if n]
        types = self.controller.claim_inputs(id(self), names)
        recipe_id = 0
        if "NOT_FOUND" not in types and "IN_USE" not in types:
            recipe_id = len(self.inputs) + 1
            self.inputs[recipe_id] = InputRecipe(names, types, struct.Struct(">" + "".join(FORMATS[t] for t in types)))
        self._reply(MSG_SETUP_INPUTS, bytes([recipe_id]) + ",".join(types).encode())

    def _data(self, recipe: InputRecipe, body: bytes) -> None:
        if len(body) != recipe.layout.size:
            return  # not this recipe's package: the controller drops it too
        flat = recipe.layout.unpack(body)
        values: dict[str, Any] = {}
        at = 0
        for name, rtde_type in zip(recipe.names, recipe.types, strict=True):
            width = _width(rtde_type)
            values[name] = flat[at] if width == 1 else flat[at:at + width]
            at += width
        self.controller.write_inputs(values)

    def frame(self, now: float, tick: float) -> bytes | None:
        """The output package due at ``now``, or None; the controller's lock is held."""
        if not self.started or self.output_layout is None or now + tick / 4 < self.next_send:
            return None
        self.next_send = self.next_send + self.period if self.next_send + self.period > now else now + self.period
        values: list[Any] = []
        for get in self.output_getters:
            values.extend(get(self.controller.robot))
        return self.output_layout.pack(self.output_layout.size, MSG_DATA, 1, *values)

    def _reply(self, kind: int, body: bytes) -> None:
        self.conn.send(HEADER.pack(HEADER.size + len(body), kind) + body)


class ProgramAssembler:
    """Cuts a URScript stream into programs: ``def``/``sec`` blocks up to ``end`` at column 0, else one line each."""

    def __init__(self) -> None:
        self._pending = ""
        self._block: list[str] = []

    def feed(self, text: str) -> list[str]:
        """The programs that ``text`` completes."""
        self._pending += text
        programs: list[str] = []
        while "\n" in self._pending:
            line, self._pending = self._pending.split("\n", 1)
            if self._block:
                self._block.append(line)
                if line.rstrip() == "end":
                    programs.append("\n".join(self._block) + "\n")
                    self._block = []
            elif line.startswith(("def ", "sec ")):
                self._block = [line]
            elif line.strip():
                programs.append(line + "\n")
        return programs


class Server:
    """The listening sockets, one session thread per connection, and the controller's cycle."""

    def __init__(self, host: str, controller: Controller, rtde_hz: float) -> None:
        self.host = host
        self.controller = controller
        self.rtde_hz = rtde_hz
        self.stopping = threading.Event()
        self.rtde_sessions: dict[Connection, RtdeSession] = {}
        self.clients: set[Connection] = set()
        self.open_by_port: Counter[int] = Counter()
        self.total_by_port: Counter[int] = Counter()
        self.listeners: dict[socket.socket, int] = {}
        serve: dict[int, Callable[[Connection], None]] = {RTDE_PORT: self._serve_rtde,
                                                          DASHBOARD_PORT: self._serve_dashboard}
        serve.update(dict.fromkeys(SCRIPT_PORTS, self._serve_script))
        for port in serve:
            self.listeners[self._listen(port)] = port
        self.control_socket = self._listen(0)
        self.listeners[self.control_socket] = 0
        self._serve = serve

    @property
    def control_port(self) -> int:
        return int(self.control_socket.getsockname()[1])

    def _listen(self, port: int) -> socket.socket:
        sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind((self.host, port))
        sock.listen(16)
        return sock

    def run(self) -> None:
        """Serve until ``stopping`` is set: the accept loop here, the cycle in a thread of its own."""
        threading.Thread(target=self._cycle, name="fake-ur-cycle", daemon=True).start()
        with selectors.DefaultSelector() as selector:
            for sock in self.listeners:
                selector.register(sock, selectors.EVENT_READ)
            while not self.stopping.is_set():
                for key, _ in selector.select(timeout=0.1):
                    self._accept(key.fileobj)  # type: ignore[arg-type]
        self._shutdown()

    def _accept(self, listener: socket.socket) -> None:
        try:
            sock, _ = listener.accept()
        except OSError:
            return
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        port = self.listeners[listener]
        conn = Connection(sock, port, self._closed)
        serve = self._serve_control if port == 0 else self._serve[port]
        if port:
            with self.controller.lock:
                self.clients.add(conn)
                self.open_by_port[port] += 1
                self.total_by_port[port] += 1
        threading.Thread(target=self._session, args=(serve, conn), name=f"fake-ur-{port}", daemon=True).start()

    def _session(self, serve: Callable[[Connection], None], conn: Connection) -> None:
        try:
            serve(conn)
        finally:
            conn.close()

    def _closed(self, conn: Connection) -> None:
        with self.controller.lock:
            if conn in self.clients:
                self.clients.discard(conn)
                self.open_by_port[conn.port] -= 1
            session = self.rtde_sessions.pop(conn, None)
            if session is not None:
                self.controller.release_inputs(id(session))

    def _cycle(self) -> None:
        period = 1.0 / self.rtde_hz
        last = next_tick = time.monotonic()
        while not self.stopping.is_set():
            next_tick += period
            delay = next_tick - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            elif delay < -0.1:
                next_tick = time.monotonic()  # starved: go on from now instead of bursting
            now = time.monotonic()
            ctl = self.controller
            with ctl.lock:
                ctl.tick(now, min(now - last, 0.1))
                frames = [] if ctl.muted else [(s.conn, s.frame(now, period)) for s in self.rtde_sessions.values()]
            last = now
            for conn, frame in frames:
                if frame is not None:
                    conn.send(frame)

    def _serve_rtde(self, conn: Connection) -> None:
        ctl = self.controller
        session = RtdeSession(conn, ctl, self.rtde_hz)
        with ctl.lock:
            self.rtde_sessions[conn] = session
        buffer = bytearray()
        while chunk := conn.recv():
            buffer += chunk
            while len(buffer) >= HEADER.size:
                size, kind = HEADER.unpack_from(buffer)
                if size < HEADER.size:
                    return  # not RTDE: the controller hangs up too
                if len(buffer) < size:
                    break
                payload = bytes(buffer[HEADER.size:size])
                del buffer[:size]
                with ctl.lock:
                    if not ctl.muted:
                        try:
                            session.handle(kind, payload)
                        except (struct.error, UnicodeDecodeError):
                            return  # a malformed message: the controller hangs up too

    def _serve_dashboard(self, conn: Connection) -> None:
        ctl = self.controller
        if not ctl.muted:
            conn.send(b"Connected: Universal Robots Dashboard Server\n")
        for line in _lines(conn):
            if ctl.muted or not line.strip():
                continue
            with ctl.lock:
                reply = ctl.dashboard(line)
            conn.send(reply.encode() + b"\n")
            if line.strip().lower() == "quit":
                conn.finish()
                return

    def _serve_script(self, conn: Connection) -> None:
        assembler = ProgramAssembler()
        while chunk := conn.recv():
            if self.controller.muted:
                continue
            for program in assembler.feed(chunk.decode(errors="replace")):
                with self.controller.lock:
                    self.controller.run_program(program)

    def _serve_control(self, conn: Connection) -> None:
        for line in _lines(conn):
            if line.strip():
                conn.send(json.dumps(self._control(line)).encode() + b"\n")

    def _control(self, line: str) -> dict[str, Any]:
        """One test request (JSON object with "cmd"), answered with a JSON object that says "ok"."""
        ctl = self.controller
        try:
            request = json.loads(line)
            cmd = request["cmd"]
            with ctl.lock:
                if cmd == "status":
                    status = ctl.status()
                    ports = (RTDE_PORT, DASHBOARD_PORT, *SCRIPT_PORTS)
                    status["clients"] = {str(p): self.open_by_port[p] for p in ports}
                    status["connections_total"] = {str(p): n for p, n in self.total_by_port.items()}
                    return status
                if cmd == "protective_stop":
                    ctl.protective_stop()
                elif cmd == "emergency_stop":
                    ctl.emergency_stop(bool(request["pressed"]))
                elif cmd == "set_wrench":
                    wrench = tuple(float(x) for x in request["wrench"])
                    if len(wrench) != 6:
                        raise ValueError("wrench needs 6 numbers: fx, fy, fz, tx, ty, tz")
                    ctl.robot.wrench = wrench
                elif cmd == "drop_clients":
                    for conn in list(self.clients):
                        conn.close(abrupt=True)
                elif cmd == "mute":
                    ctl.muted = bool(request["on"])
                else:
                    raise ValueError(f"unknown cmd {cmd!r}: status, protective_stop, emergency_stop, set_wrench, "
                                     "drop_clients, mute")
            return {"ok": True}
        except (ValueError, KeyError, TypeError) as exc:
            return {"ok": False, "error": f"{type(exc).__name__}: {exc}"}

    def _shutdown(self) -> None:
        for sock in self.listeners:
            sock.close()
        with self.controller.lock:
            connections = list(self.clients)
        for conn in connections:
            conn.close()


def _lines(conn: Connection) -> Iterable[str]:
    """The text lines a connection brings, without their line ends."""
    buffer = b""
    while chunk := conn.recv():
        buffer += chunk
        while b"\n" in buffer:
            line, buffer = buffer.split(b"\n", 1)
            yield line.decode(errors="replace").rstrip("\r")


# ------------------------------------------------------------------------------------------ main


def _loopback_host(text: str) -> str:
    try:
        address = ipaddress.ip_address(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"{text!r} is not an IP address") from exc
    if address not in LOOPBACK:
        raise argparse.ArgumentTypeError(f"{text} is not a loopback address: the fake binds only in 127.0.0.0/8")
    return text


def _joints(text: str) -> Joints:
    values = tuple(float(x) for x in text.split(","))
    if len(values) != 6:
        raise argparse.ArgumentTypeError("--initial-q needs 6 comma-separated joint angles in rad")
    return values


def main(argv: list[str] | None = None) -> int:
    """Run the fake until SIGTERM/SIGINT; prints ``fake-ur ready control=HOST:PORT`` once every port listens."""
    parser = argparse.ArgumentParser(prog="python -m tests.hal.drivers.fake_ur", description=__doc__.split("\n")[0])
    parser.add_argument("--host", type=_loopback_host, required=True, help="loopback address to bind (127.0.0.0/8)")
    parser.add_argument("--serial", default=DEFAULT_SERIAL, help="what the dashboard's 'get serial number' answers")
    parser.add_argument("--mute", action="store_true", help="accept on every port, never answer")
    parser.add_argument("--rtde-hz", type=float, default=500.0, help="controller cycle and RTDE output cap")
    parser.add_argument("--initial-q", type=_joints, default=INITIAL_Q, help="6 joint angles in rad, comma-separated")
    args = parser.parse_args(argv)
    if not 1.0 <= args.rtde_hz <= 1000.0:
        parser.error("--rtde-hz must be within [1, 1000]")

    controller = Controller(serial=args.serial, initial_q=args.initial_q, muted=args.mute)
    try:
        server = Server(args.host, controller, args.rtde_hz)
    except OSError as exc:
        print(f"fake-ur: cannot listen on {args.host}: {exc} (is another fake or a robot using these ports?)",
              file=sys.stderr)
        return 1

    def stop(signum: int, frame: object) -> None:
        server.stopping.set()

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    print(f"fake-ur ready control={args.host}:{server.control_port}", flush=True)
    server.run()
    return 0


if __name__ == "__main__":
    sys.exit(main())
