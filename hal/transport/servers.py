"""Servers that put any HAL device on the zenoh keys of a cell.

Each server declares its queryables and publishers, then its liveliness token ``alive/<device>``
(the token means "ready"), and on ``close()`` undeclares the token first and everything else after,
before the caller closes the session.

Boundary rules (docs/hal.md): every request is parsed and checked before the device sees it; a bad
one gets ``{"ok": false, "error": ...}`` naming the problem and the device does not act. The arm
server checks trajectories against the joint limits and the current position itself, whatever arm
is behind it, and refuses a second ``arm/execute`` while one motion runs (never queued, never
interleaved). ``arm/stop`` is handled on its own thread so it never waits behind an execute.
"""

from __future__ import annotations

import threading
import time
from types import TracebackType
from typing import Any, Self

import zenoh

from hal.interfaces import Camera, DeviceError, Gripper, WatchdogArm
from hal.messages import (
    ArmMode,
    CameraInfo,
    GripperCommand,
    JointTrajectory,
    MessageError,
    capture_validity,
    dumps,
    encode_frame,
    ok_reply,
    parse_payload,
)
from hal.robot import UR5E_LIMITS, JointLimits
from hal.trajectory_limits import START_TOLERANCE, validate_trajectory
from hal.transport.heartbeat import parse_heartbeat
from hal.transport.keys import ARM, CAMERA, GRIPPER, KeySpace
from hal.transport.serving import PeriodicThread, Stamped, Worker, query_worker, stamped_query_worker
from hal.transport.wire import BYTES, JSON, log, query_payload, refusal, send_reply, stamp_attachment


class _DeviceServer:
    """Declarations, threads and the liveliness token of one device server."""

    def __init__(self, session: zenoh.Session, keys: KeySpace, device: str) -> None:
        self.session = session
        self.keys = keys
        self.device = device
        self._declared: list[Any] = []
        self._threads: list[Worker[Any] | PeriodicThread] = []
        self._token: zenoh.LivelinessToken | None = None
        self._started = False
        self._closed = False

    def _queryable(self, key: str, worker: Worker[zenoh.Query]) -> None:
        self._declared.append(self.session.declare_queryable(key, worker.enqueue))
        self._threads.append(worker)

    def _stamped_queryable(self, key: str, worker: Worker[Stamped]) -> None:
        """Queries handed over with their arrival time, so a handler can drop one its sender gave up on."""
        self._declared.append(self.session.declare_queryable(key, lambda q: worker.enqueue((time.monotonic(), q))))
        self._threads.append(worker)

    def _declare(self) -> None:
        raise NotImplementedError

    def start(self) -> Self:
        """Declare everything and start serving; the liveliness token comes last."""
        if self._started:
            raise RuntimeError(f"{self.device} server already started")
        if self._closed:
            raise RuntimeError(f"{self.device} server was closed; make a new one")
        self._started = True
        self._declare()
        for thread in self._threads:
            thread.start()
        self._token = self.session.liveliness().declare_token(self.keys.alive(self.device))
        log.info("%s server ready on %s", self.device, self.keys.prefix)
        return self

    def _before_threads_close(self) -> None:
        """Hook: stop device activity (the arm's motion) before the worker threads are joined."""

    def close(self) -> None:
        """Withdraw the token, stop taking requests, finish the threads, undeclare the rest (safe twice)."""
        if self._closed:
            return
        self._closed = True
        if self._token is not None:
            _undeclare(self._token)
            self._token = None
        for entity in self._declared:
            if not isinstance(entity, zenoh.Publisher):
                _undeclare(entity)
        self._before_threads_close()
        for thread in self._threads:
            thread.close()
        for entity in self._declared:
            if isinstance(entity, zenoh.Publisher):
                _undeclare(entity)
        self._declared.clear()

    def __enter__(self) -> Self:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _undeclare(entity: Any) -> None:
    try:
        entity.undeclare()
    except zenoh.ZError as exc:  # already undeclared
        log.debug("undeclare failed: %s", exc)


class ArmServer(_DeviceServer):
    """``arm/state`` publisher, ``arm/execute``, ``arm/stop`` and ``arm/reset`` queryables, ``arm/heartbeat``
    subscriber, ``alive/arm``.

    ``limits`` (default the UR5e's) are checked at the boundary before the arm is asked; pass
    None to leave the checks to the arm alone. Each valid controller heartbeat is handed to the
    arm's ``heartbeat()`` (:class:`hal.interfaces.WatchdogArm`); a malformed one is counted and
    dropped, so junk on the key never keeps a watchdog fed.
    """

    def __init__(self, session: zenoh.Session, arm: WatchdogArm, keys: KeySpace, state_rate_hz: float = 500.0, *,
                 limits: JointLimits | None = UR5E_LIMITS, start_tolerance: float = START_TOLERANCE) -> None:
        super().__init__(session, keys, ARM)
        self.arm = arm
        self.state_rate_hz = state_rate_hz
        self.limits = limits
        self.start_tolerance = start_tolerance
        self._publisher: zenoh.Publisher | None = None
        self._seq = 0
        self._motion_lock = threading.Lock()
        self._motion: threading.Thread | None = None
        self._busy = False  # a motion was accepted and its reply is not yet built
        self.heartbeats = 0
        self.bad_heartbeats = 0

    def _declare(self) -> None:
        self._publisher = self.session.declare_publisher(
            self.keys.arm_state, encoding=JSON, congestion_control=zenoh.CongestionControl.BLOCK,
            priority=zenoh.Priority.REAL_TIME, express=True)
        self._declared.append(self._publisher)
        self._threads.append(PeriodicThread("arm-state", self.state_rate_hz, self._publish_state))
        self._queryable(self.keys.arm_execute, query_worker("arm-execute", self._on_execute))
        self._queryable(self.keys.arm_reset, query_worker("arm-reset", self._on_reset))
        stop_worker: Worker[zenoh.Query | zenoh.Sample] = Worker("arm-stop", self._on_stop)
        self._queryable(self.keys.arm_stop, stop_worker)  # type: ignore[arg-type]
        self._declared.append(self.session.declare_subscriber(self.keys.arm_stop, stop_worker.enqueue))
        beat_worker: Worker[zenoh.Sample] = Worker("arm-heartbeat", self._on_heartbeat)
        self._threads.append(beat_worker)
        self._declared.append(self.session.declare_subscriber(self.keys.arm_heartbeat, beat_worker.enqueue))

    def _on_heartbeat(self, sample: zenoh.Sample) -> None:
        try:
            parse_heartbeat(sample.payload.to_bytes())
        except MessageError as exc:
            self.bad_heartbeats += 1
            if self.bad_heartbeats == 1:
                log.warning("arm/heartbeat: dropped a malformed heartbeat (%s); further ones are counted only", exc)
            return
        self.heartbeats += 1
        self.arm.heartbeat()

    def _publish_state(self) -> None:
        assert self._publisher is not None
        self._seq += 1
        stamp = stamp_attachment(self._seq)  # before the read: the state is at least as new as its stamp
        self._publisher.put(dumps(self.arm.read_state().to_json()), attachment=stamp)

    def _on_execute(self, query: zenoh.Query) -> None:
        """Parse, refuse if busy, check limits and start position, then start the motion thread."""
        try:
            traj = JointTrajectory.from_json(parse_payload(query_payload(query), JointTrajectory.SCHEMA))
        except MessageError as exc:
            send_reply(query, refusal(f"arm/execute refused: {exc}", outcome="refused"))
            return
        with self._motion_lock:
            if self._closed:
                send_reply(query, refusal("arm/execute refused: the arm server is shutting down",
                                          outcome="refused"))
                return
            if self._busy:
                send_reply(query, refusal("arm/execute refused: a trajectory is already executing; a second "
                                          "execute is refused, not queued (wait for the reply or send arm/stop)",
                                          outcome="refused"))
                return
            if self.limits is not None:
                try:
                    validate_trajectory(traj, self.limits, self.arm.read_state().q,
                                        start_tolerance=self.start_tolerance)
                except MessageError as exc:
                    send_reply(query, refusal(f"arm/execute refused: {exc}", outcome="refused"))
                    return
            self._busy = True
            self._motion = threading.Thread(target=self._run_motion, args=(query, traj), name="arm-motion",
                                            daemon=True)
            self._motion.start()

    def _run_motion(self, query: zenoh.Query, traj: JointTrajectory) -> None:
        send_reply(query, self._execute(traj))

    def _execute(self, traj: JointTrajectory) -> bytes:
        """Run the motion and return the reply; the arm is free again before the reply leaves, so a
        client may send its next execute the moment it has the answer."""
        try:
            return self._motion_reply(traj)
        finally:
            with self._motion_lock:
                self._busy = False

    def _motion_reply(self, traj: JointTrajectory) -> bytes:
        try:
            state = self.arm.execute(traj)
        except DeviceError as exc:
            fields: dict[str, Any] = {"outcome": "refused"}
            try:
                after = self.arm.read_state()
                fields["state"] = after.to_json()
                if after.mode not in (ArmMode.IDLE, ArmMode.MOVING):
                    fields["outcome"] = after.mode.value
                if self.arm.last_stop_cause == "watchdog":  # a protective stop, and why
                    fields["outcome"] = "watchdog"
            except DeviceError:
                pass
            return refusal(str(exc), **fields)
        except Exception as exc:
            log.exception("arm execute failed")
            return refusal(f"internal device error: {type(exc).__name__}: {exc}", outcome="fault")
        return ok_reply(outcome="completed", state=state.to_json())

    def _on_stop(self, item: zenoh.Query | zenoh.Sample) -> None:
        self.arm.stop()
        if isinstance(item, zenoh.Query):
            send_reply(item, ok_reply(state=self.arm.read_state().to_json()))

    def _on_reset(self, query: zenoh.Query) -> None:
        try:
            self.arm.reset()
            reply = ok_reply(state=self.arm.read_state().to_json())
        except DeviceError as exc:
            reply = refusal(f"arm/reset refused: {exc}")
        send_reply(query, reply)

    def _before_threads_close(self) -> None:
        with self._motion_lock:
            motion = self._motion
        if motion is not None and motion.is_alive():
            try:
                self.arm.stop()
            except DeviceError as exc:
                log.warning("could not stop the arm while closing: %s", exc)
            motion.join(5.0)


class GripperServer(_DeviceServer):
    """``gripper/state`` publisher, ``gripper/command`` queryable, ``alive/gripper``.

    Commands run one at a time in arrival order; the reply comes once the fingers settled.
    """

    def __init__(self, session: zenoh.Session, gripper: Gripper, keys: KeySpace,
                 state_rate_hz: float = 50.0) -> None:
        super().__init__(session, keys, GRIPPER)
        self.gripper = gripper
        self.state_rate_hz = state_rate_hz
        self._publisher: zenoh.Publisher | None = None
        self._seq = 0

    def _declare(self) -> None:
        self._publisher = self.session.declare_publisher(
            self.keys.gripper_state, encoding=JSON, congestion_control=zenoh.CongestionControl.DROP, express=True)
        self._declared.append(self._publisher)
        self._threads.append(PeriodicThread("gripper-state", self.state_rate_hz, self._publish_state))
        self._stamped_queryable(self.keys.gripper_command, stamped_query_worker("gripper-command", self._on_command))

    def _publish_state(self) -> None:
        assert self._publisher is not None
        self._seq += 1
        self._publisher.put(dumps(self.gripper.read_state().to_json()), attachment=stamp_attachment(self._seq))

    def _on_command(self, item: Stamped) -> None:
        arrived, query = item
        try:
            command = GripperCommand.from_json(parse_payload(query_payload(query), GripperCommand.SCHEMA))
        except MessageError as exc:
            send_reply(query, refusal(f"gripper/command refused: {exc}"))
            return
        waited = time.monotonic() - arrived
        if command.valid_for_s is not None and waited > command.valid_for_s:
            send_reply(query, refusal(f"gripper/command dropped: it waited {waited:.2f} s behind other commands, "
                                      f"longer than its sender's {command.valid_for_s:.2f} s"))
            return
        try:
            state = self.gripper.command(command)
        except DeviceError as exc:
            send_reply(query, refusal(f"gripper/command failed: {exc}"))
            return
        send_reply(query, ok_reply(state=state.to_json()))


class CameraServer(_DeviceServer):
    """``camera/info`` and ``camera/capture`` queryables, ``alive/camera``.

    A capture reply is one encoded frame (:func:`hal.messages.encode_frame`, encoding
    application/octet-stream, timing attachment); a failure is a JSON error reply.
    """

    def __init__(self, session: zenoh.Session, camera: Camera, keys: KeySpace) -> None:
        super().__init__(session, keys, CAMERA)
        self.camera = camera
        self._seq = 0

    def _declare(self) -> None:
        self._queryable(self.keys.camera_info, query_worker("camera-info", self._on_info))
        self._stamped_queryable(self.keys.camera_capture, stamped_query_worker("camera-capture", self._on_capture))

    def _on_info(self, query: zenoh.Query) -> None:
        info: CameraInfo = self.camera.info()
        send_reply(query, ok_reply(info=info.to_json()))

    def _on_capture(self, item: Stamped) -> None:
        """Captures run in arrival order; one whose sender has stopped waiting is dropped, not rendered."""
        arrived, query = item
        try:
            valid_for_s = capture_validity(query_payload(query))
        except MessageError as exc:
            send_reply(query, refusal(f"camera/capture refused: {exc}"))
            return
        waited = time.monotonic() - arrived
        if valid_for_s is not None and waited > valid_for_s:
            send_reply(query, refusal(f"camera/capture dropped: it waited {waited:.2f} s behind other captures, "
                                      f"longer than its sender's {valid_for_s:.2f} s"))
            return
        try:
            frame = self.camera.read()
        except DeviceError as exc:
            send_reply(query, refusal(f"camera/capture failed: {exc}"))
            return
        self._seq += 1
        send_reply(query, encode_frame(frame), encoding=BYTES, attachment=stamp_attachment(self._seq))


class StationServers:
    """The running servers of a station; ``close()`` stops them, last started first (safe twice)."""

    def __init__(self, servers: list[_DeviceServer]) -> None:
        self.servers = servers

    def close(self) -> None:
        for server in reversed(self.servers):
            server.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()


def serve_devices(session: zenoh.Session, keys: KeySpace, *, arm: WatchdogArm | None = None,
                  gripper: Gripper | None = None, camera: Camera | None = None,
                  state_rate_hz: float = 500.0) -> StationServers:
    """Start a server for each device given, on ``session``; if one fails to start, the others are closed."""
    started: list[_DeviceServer] = []
    pending: list[_DeviceServer] = []
    if arm is not None:
        pending.append(ArmServer(session, arm, keys, state_rate_hz))
    if gripper is not None:
        pending.append(GripperServer(session, gripper, keys))
    if camera is not None:
        pending.append(CameraServer(session, camera, keys))
    try:
        for server in pending:
            server.start()
            started.append(server)
    except Exception:
        StationServers(started).close()
        raise
    return StationServers(started)
