"""The simulator's side of fault injection: what each named fault does to the world and the devices.

:class:`FaultActuator` wraps a simulated station's arm, gripper and camera (``attach``) and acts a
fault out when told (``fire(name)``): a physical perturbation of the world, a protective or
emergency stop half-way through the next trajectory, a gripper that does not close, a camera that
drops or spoils its next frame, device servers that stop serving (liveliness goes) and come back
(``revive``), or the controller's heartbeat falling silent half-way through a motion.

It runs where the simulator runs: in the controller's process for the embedded and in-process
stations, or in ``cell devices --sim``, which serves it on ``shoepack/<cell>/sim/fault``
(:class:`FaultServer`) so a controller reaching the station through a ``station.toml`` can fire
faults too (:class:`RemoteFaults`). Which fault fires when (the N-th skill of a pair) is decided on
the controller's side (:class:`cell.faults.FaultInjector`), which sees the skills start.
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import zenoh

from hal.interfaces import CommandRefusedError, Device, DeviceError
from hal.messages import ArmMode, GripperCommand, GripperState, MessageError, RgbdFrame, parse_payload
from hal.transport.clients import DEFAULT_TIMEOUT, ZenohDevice
from hal.transport.keys import ARM, CAMERA, GRIPPER, KeySpace
from hal.transport.servers import ArmServer, CameraServer, GripperServer
from hal.transport.serving import Worker, query_worker
from hal.transport.wire import log, query_payload, refusal, send_reply

LINK_DROP_S = 2.0
HOLES_FRACTION = 0.9
STALL_S = 10.0
"""camera_stall: the longest a stalled capture hangs (real seconds) when the caller gives no timeout."""
STALL_MARGIN_S = 0.5
"""heartbeat_stall: the silence starts at least the watchdog plus this before the motion's end."""
FAULT_SCHEMA = "shoepack.sim_fault/1"
WORLD_FAULTS = frozenset({"slip", "topple_overshoot", "topple_stuck", "contact_wrong", "empty_grasp"})
CAMERA_FAULTS = frozenset({"camera_lost", "camera_black", "depth_holes", "camera_stall"})
MID_MOTION_FAULTS = frozenset({"protective_stop", "estop", "device_killed", "link_drop", "heartbeat_stall"})
KILLS = {"device_killed": (ARM, GRIPPER, CAMERA), "link_drop": (ARM, GRIPPER, CAMERA), "camera_killed": (CAMERA,)}
"""Which device servers each kill fault stops."""
ACTED_HERE = WORLD_FAULTS | CAMERA_FAULTS | MID_MOTION_FAULTS | {"gripper_no_close", "camera_killed"}


def fault_key(keys: KeySpace) -> str:
    return f"{keys.prefix}/sim/fault"


@dataclass
class MotionLog:
    """Every execute request the simulated arm received: (wall monotonic time, sim time, duration)."""

    requests: list[tuple[float, float, float]] = field(default_factory=list)

    def after(self, t_monotonic: float) -> int:
        """How many execute requests came after ``t_monotonic`` (time.monotonic())."""
        return sum(1 for t, _, _ in self.requests if t > t_monotonic)


class DeviceServing:
    """The zenoh servers of a simulated station's devices, which a fault may stop and bring back.

    ``servers`` is what ``SimulatedCell.serve`` / ``SimStation.serve`` returned; the device servers in it
    (arm, gripper, camera) can be stopped by name and started again, the rest (sim control) stay.
    """

    def __init__(self, session: zenoh.Session, keys: KeySpace, sim: Any, servers: Any) -> None:
        self.session, self.keys, self.sim = session, keys, sim
        self._lock = threading.Lock()
        self.devices: dict[str, Any] = {}
        self.others: list[Any] = []
        for server in servers.servers:
            if isinstance(server, (ArmServer, GripperServer, CameraServer)):
                self.devices[server.device] = server
            else:
                self.others.append(server)

    def stop(self, names: tuple[str, ...]) -> None:
        with self._lock:
            gone = [self.devices.pop(n) for n in names if n in self.devices]
        for server in gone:
            server.close()

    def restart(self, names: tuple[str, ...]) -> None:
        with self._lock:
            for name in names:
                if name in self.devices:
                    continue
                if name == ARM:
                    server: Any = ArmServer(self.session, self.sim.arm, self.keys, self.sim.state_rate_hz)
                elif name == GRIPPER:
                    server = GripperServer(self.session, self.sim.gripper, self.keys)
                else:
                    server = CameraServer(self.session, self.sim.camera, self.keys)
                self.devices[name] = server.start()

    def close(self) -> None:
        with self._lock:
            servers, self.devices = [*self.others, *self.devices.values()], {}
            self.others = []
        for server in reversed(servers):
            server.close()


class FaultActuator:
    """Acts named faults out on a simulated world and its devices (see module docstring).

    ``serving`` (None for the in-process DirectStation) is how killed devices stop serving; without
    it they are disconnected instead. ``heartbeat`` is the controller's heartbeat sender when the
    controller runs in this process (the embedded station), for ``heartbeat_stall``.
    """

    def __init__(self, world: Any, sim: Any, serving: DeviceServing | None = None, *, seed: int = 0,
                 heartbeat: Any = None) -> None:
        self.world, self.sim, self.serving, self.heartbeat = world, sim, serving, heartbeat
        self.rng = np.random.default_rng(seed)
        self.motions = MotionLog()
        self.stops: list[tuple[str, float]] = []  # (name, monotonic time) of every stop/kill fired
        self.delivered: list[str] = []  # camera and gripper faults the device actually acted out
        self._mid_motion: str | None = None
        self._camera: str | None = None
        self._gripper_no_close = False
        self._killed: tuple[str, ...] = ()
        self._lock = threading.Lock()

    def applies(self, name: str) -> str | None:
        """Why ``name`` cannot be acted out here, or None."""
        if name == "heartbeat_stall":
            if self.heartbeat is None:
                return "heartbeat_stall needs the controller in the simulator's process (the embedded zenoh station)"
            if self.sim.arm.watchdog_s is None:
                return "heartbeat_stall needs the simulated arm's watchdog (it is off)"
        if name not in ACTED_HERE:
            return f"fault {name!r} is not acted out by the simulator"
        return None

    # ------------------------------------------------------------------------------ wiring

    def attach(self) -> FaultActuator:
        arm, gripper, camera = self.sim.arm, self.sim.gripper, self.sim.camera
        execute, command, read = arm.execute, gripper.command, camera.read
        clock = arm.clock

        def recorded_execute(trajectory: Any, timeout: float | None = None) -> Any:
            self.motions.requests.append((time.monotonic(), clock.now(), float(trajectory.duration)))
            with self._lock:
                stop, self._mid_motion = self._mid_motion, None
            if stop is not None:
                duration = float(trajectory.duration)
                at = 0.5 * duration
                if stop == "heartbeat_stall":  # leave the watchdog enough of the motion to notice the silence
                    at = max(0.0, min(at, duration - arm.watchdog_s - STALL_MARGIN_S))
                arm.clock = _TriggerClock(clock, clock.now() + at, lambda: self._fire_mid_motion(stop),
                                          paced=stop == "heartbeat_stall")
            try:
                return execute(trajectory, timeout)
            finally:
                arm.clock = clock
                if stop == "heartbeat_stall" and self.heartbeat is not None:
                    self.heartbeat.resume()  # the controller is back; the arm has stopped by then

        def faulty_command(cmd: GripperCommand, timeout: float | None = None) -> GripperState:
            with self._lock:
                fail, self._gripper_no_close = self._gripper_no_close and cmd.close, \
                    self._gripper_no_close and not cmd.close
            if fail:  # the fingers never inflate: nothing is grasped, the world is not asked
                clock.sleep(gripper.settle_s)
                self.delivered.append("gripper_no_close")
                return GripperState(closed=False, holding=False, stamp=clock.now())
            state: GripperState = command(cmd, timeout)
            return state

        def faulty_read(timeout: float | None = None) -> RgbdFrame:
            with self._lock:
                fault, self._camera = self._camera, None
            if fault is not None:
                self.delivered.append(fault)
            if fault == "camera_lost":
                raise DeviceError(f"capture timed out after {timeout} s: no frame delivered (camera_lost)")
            if fault == "camera_stall":  # the capture hangs: the caller waits its whole timeout, then gives up
                time.sleep(STALL_S if timeout is None else min(timeout, STALL_S))
                raise DeviceError(f"no frame within {timeout} s: the camera stalled (camera_stall)")
            frame: RgbdFrame = read(timeout)
            if fault == "camera_black":
                return RgbdFrame(np.zeros_like(frame.color), np.zeros_like(frame.depth), frame.intrinsics,
                                 frame.stamp, frame.seq)
            if fault == "depth_holes":
                depth = np.array(frame.depth)
                depth[self.rng.random(depth.shape) < HOLES_FRACTION] = 0
                return RgbdFrame(frame.color, depth, frame.intrinsics, frame.stamp, frame.seq)
            return frame

        arm.execute, gripper.command, camera.read = recorded_execute, faulty_command, faulty_read
        return self

    # ------------------------------------------------------------------------------ firing

    def fire(self, name: str) -> None:
        """Act ``name`` out now (world, camera, gripper, kill) or arm it for the next motion."""
        why = self.applies(name)
        if why is not None:
            raise ValueError(why)
        if name in WORLD_FAULTS:
            self.world.inject(name)
        elif name in CAMERA_FAULTS:
            with self._lock:
                self._camera = name
        elif name == "gripper_no_close":
            with self._lock:
                self._gripper_no_close = True
        elif name in MID_MOTION_FAULTS:
            with self._lock:
                self._mid_motion = name
        elif name == "camera_killed":
            self.stops.append((name, time.monotonic()))
            self.kill(KILLS[name])

    def at_next_motion(self, name: str) -> None:
        """Act ``name`` out half-way through the next trajectory instead (a stop or a kill, e.g. camera_killed)."""
        if name not in MID_MOTION_FAULTS and name not in KILLS:
            raise ValueError(f"fault {name!r} cannot be acted out mid-motion")
        with self._lock:
            self._mid_motion = name

    def _fire_mid_motion(self, name: str) -> None:
        """From the arm's control loop, half-way through a trajectory."""
        arm = self.sim.arm
        self.stops.append((name, time.monotonic()))
        if name == "protective_stop":
            _from_thread(arm.protective_stop, lambda: arm.mode is ArmMode.PROTECTIVE_STOP)
        elif name == "estop":
            _from_thread(arm.emergency_stop, lambda: arm.mode is ArmMode.EMERGENCY_STOP)
        elif name == "heartbeat_stall":
            self.heartbeat.pause()  # the controller falls silent; the arm's own watchdog must notice
        else:
            self.kill(KILLS[name])
            if name == "link_drop":
                timer = threading.Timer(LINK_DROP_S, self.revive)
                timer.daemon = True
                timer.start()

    def kill(self, names: tuple[str, ...] = (ARM, GRIPPER, CAMERA)) -> None:
        """The devices stop serving (zenoh) or are disconnected (direct); a moving arm stops."""
        with self._lock:
            if self._killed:
                return
            self._killed = names
        sim = self.sim
        if self.serving is not None:
            threading.Thread(target=self.serving.stop, args=(names,), name="kill-servers", daemon=True).start()
            if ARM in names:
                _from_thread(sim.arm.stop, lambda: sim.arm.stop_requested)
        else:
            devices = [_device(sim, n) for n in names]
            _from_thread(lambda: [d.close() for d in devices], lambda: not any(d.is_connected for d in devices))

    def revive(self) -> None:
        """The devices are back (serving again / connected); the cell still waits for an operator."""
        with self._lock:
            names, self._killed = self._killed, ()
        if not names:
            return
        if self.serving is not None:
            self.serving.restart(names)
        else:
            for name in names:
                device = _device(self.sim, name)
                if not device.is_connected:
                    device.connect()

    def reset_arm(self) -> None:
        """What the operator does at the arm after a protective or emergency stop (its reset button)."""
        self.sim.arm.reset()


def _device(sim: Any, name: str) -> Device:
    """The simulated station's device called ``name`` (ARM, GRIPPER or CAMERA)."""
    devices: dict[str, Device] = {ARM: sim.arm, GRIPPER: sim.gripper, CAMERA: sim.camera}
    return devices[name]


def _from_thread(action: Callable[[], Any], done: Callable[[], bool], timeout: float = 2.0) -> None:
    """Run ``action`` on its own thread (it may wait for the control loop that calls us) until ``done``."""
    threading.Thread(target=action, name="fault-action", daemon=True).start()
    deadline = time.monotonic() + timeout
    while not done() and time.monotonic() < deadline:
        time.sleep(0.0005)


class _TriggerClock:
    """The arm's clock during one trajectory: calls ``fire`` once when the loop passes ``at`` (sim s).

    ``paced``: from the trigger on, the rest of the motion also takes its sim duration in real time
    (the simulation slows to real time; the motion and its physics are unchanged), so a watchdog that
    counts real seconds sees the controller's silence even at an infinite time scale.
    """

    def __init__(self, clock: Any, at: float, fire: Callable[[], None], paced: bool = False) -> None:
        self._clock, self._at, self._fire, self._paced = clock, at, fire, paced
        self._fired = False

    @property
    def time_scale(self) -> float:
        return float(self._clock.time_scale)

    @property
    def is_virtual(self) -> bool:
        return bool(self._clock.is_virtual)

    def now(self) -> float:
        return float(self._clock.now())

    def real_seconds(self, sim_seconds: float) -> float:
        return float(self._clock.real_seconds(sim_seconds))

    def sleep(self, dt: float) -> None:
        self.sleep_until(self.now() + dt)

    def sleep_until(self, t: float) -> None:
        if not self._fired and t >= self._at:
            self._fired = True
            self._fire()
        if self._fired and self._paced:
            ahead = t - self._clock.now()
            if ahead > 0:
                time.sleep(ahead)
        self._clock.sleep_until(t)


# ------------------------------------------------------------------------------------ over zenoh


class FaultServer:
    """Serves ``sim/fault`` for a :class:`FaultActuator` (``cell devices --sim``); ``close()`` before the session.

    Request ``{"schema": "shoepack.sim_fault/1", "action": "fire", "fault": NAME}`` (or ``"revive"``,
    ``"reset_arm"``, ``"status"``); reply ``shoepack.reply/1`` with ``motions`` and ``stops`` counts.
    """

    def __init__(self, session: zenoh.Session, actuator: FaultActuator, keys: KeySpace) -> None:
        self.session, self.actuator, self.keys = session, actuator, keys
        self._worker: Worker[zenoh.Query] = query_worker(f"{keys.prefix}/sim/fault", self._on_query)
        self._queryable: Any = None

    def start(self) -> FaultServer:
        self._worker.start()
        self._queryable = self.session.declare_queryable(fault_key(self.keys), self._worker.enqueue)
        return self

    def close(self) -> None:
        if self._queryable is not None:
            try:
                self._queryable.undeclare()
            except zenoh.ZError as exc:
                log.debug("undeclare failed: %s", exc)
            self._queryable = None
        self._worker.close()

    def _on_query(self, query: zenoh.Query) -> None:
        send_reply(query, self._handle(query_payload(query)))

    def _handle(self, raw: bytes) -> bytes:
        try:
            request = parse_payload(raw, FAULT_SCHEMA)
        except MessageError as exc:
            return refusal(f"sim/fault: {exc}")
        action = request.get("action")
        try:
            if action == "fire":
                self.actuator.fire(str(request.get("fault")))
            elif action == "revive":
                self.actuator.revive()
            elif action == "reset_arm":
                self.actuator.reset_arm()
            elif action != "status":
                return refusal(f"sim/fault: unknown action {action!r} (fire, revive, reset_arm, status)")
        except (ValueError, CommandRefusedError) as exc:
            return refusal(f"sim/fault: {exc}")
        return json.dumps({"schema": "shoepack.reply/1", "ok": True, "motions": len(self.actuator.motions.requests),
                           "stops": len(self.actuator.stops)}).encode()


class RemoteFaults(ZenohDevice):
    """The controller's handle on a remote simulator's :class:`FaultServer` (same calls as the actuator)."""

    def __init__(self, session: zenoh.Session, keys: KeySpace, timeout: float = DEFAULT_TIMEOUT) -> None:
        super().__init__(session, keys, "sim", timeout)

    def _send(self, action: str, **fields: Any) -> dict[str, Any]:
        payload = json.dumps({"schema": FAULT_SCHEMA, "action": action, **fields}).encode()
        return self._call(fault_key(self.keys), payload)

    def applies(self, name: str) -> str | None:
        if name == "heartbeat_stall":
            return "heartbeat_stall needs the controller in the simulator's process (the embedded zenoh station)"
        return None if name in ACTED_HERE else f"fault {name!r} is not acted out by the simulator"

    def fire(self, name: str) -> None:
        self._send("fire", fault=name)

    def revive(self) -> None:
        self._send("revive")

    def reset_arm(self) -> None:
        self._send("reset_arm")

    def status(self) -> dict[str, Any]:
        return self._send("status")
