"""Clients that implement the HAL interfaces (Arm, Gripper, Camera) over the zenoh keys of a cell.

Each client watches its device's liveliness token. A command to a device whose token is absent
raises :class:`DeviceUnavailableError` at once (after waiting up to PRESENCE_CHECK_S for it, so a client
that has just connected does not race the token's arrival); a device that disappears while a
request is pending fails that request within a poll period instead of leaving it to its timeout.
State comes from the published ``*/state`` samples; the newest one is kept.
"""

from __future__ import annotations

import dataclasses
import json
import queue
import threading
import time
from typing import Any

import zenoh

from hal.interfaces import (
    ARM_STOP_CAUSES,
    Camera,
    CommandRefusedError,
    Device,
    DeviceAlreadyConnectedError,
    DeviceError,
    DeviceNotConnectedError,
    DeviceUnavailableError,
    Gripper,
    SupervisedArm,
)
from hal.messages import (
    CAPTURE_SCHEMA,
    CameraInfo,
    GripperCommand,
    GripperState,
    JointState,
    JointTrajectory,
    MessageError,
    Reply,
    RgbdFrame,
    decode_frame,
    dumps,
)
from hal.transport.heartbeat import DEFAULT_HEARTBEAT_PERIOD_S, HeartbeatSender
from hal.transport.keys import ARM, CAMERA, GRIPPER, KeySpace
from hal.transport.wire import BYTES, JSON, log, read_stamp

DEFAULT_TIMEOUT = 2.0
"""Seconds a request waits for its reply (an execute waits the trajectory's duration on top)."""

PRESENCE_CHECK_S = 0.2
"""How long a command waits for a device token not seen yet (a link still coming up) before failing."""

_POLL_S = 0.02
_DONE = object()


class ZenohDevice(Device):
    """Connection, liveliness watch and request/reply shared by the three clients."""

    def __init__(self, session: zenoh.Session, keys: KeySpace, device: str, timeout: float) -> None:
        if not timeout > 0:
            raise ValueError(f"timeout: expected a positive number of seconds, got {timeout}")
        self.session = session
        self.keys = keys
        self.device = device
        self.timeout = float(timeout)
        self._alive_key = keys.alive(device)
        self._present = False
        self._presence_changed = threading.Event()
        self._subscribers: list[Any] = []
        self._connected = False

    # ---------------------------------------------------------------- lifecycle

    def connect(self) -> None:
        if self._connected:
            raise DeviceAlreadyConnectedError(f"{self.device} client is already connected")
        if self.session.is_closed():
            raise DeviceNotConnectedError(f"{self.device} client: the zenoh session is closed")
        self._subscribers.append(self.session.liveliness().declare_subscriber(
            self._alive_key, self._on_liveliness, history=True))
        self._declare_subscribers()
        self._connected = True

    def _declare_subscribers(self) -> None:
        """Hook for the state subscriber."""

    def close(self) -> None:
        for sub in self._subscribers:
            try:
                sub.undeclare()
            except zenoh.ZError:  # already undeclared
                pass
        self._subscribers.clear()
        self._connected = False
        self._present = False

    @property
    def is_connected(self) -> bool:
        return self._connected

    # ---------------------------------------------------------------- presence

    def _on_liveliness(self, sample: zenoh.Sample) -> None:
        self._present = sample.kind == zenoh.SampleKind.PUT
        self._presence_changed.set()

    def device_present(self) -> bool:
        """Whether the device's liveliness token is seen now (no network round trip)."""
        return self._connected and self._present

    def wait_for_device(self, timeout: float) -> bool:
        """Wait up to ``timeout`` s for the token; True once present."""
        deadline = time.monotonic() + timeout
        while not self.device_present():
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return False
            self._presence_changed.clear()
            if not self.device_present():
                self._presence_changed.wait(min(remaining, 0.05))
        return True

    def _require_connected(self) -> None:
        if not self._connected:
            raise DeviceNotConnectedError(f"{self.device} client is not connected: call connect() first")

    def _require_present(self) -> None:
        """Raise DeviceUnavailableError unless the token is seen within PRESENCE_CHECK_S."""
        self._require_connected()
        if self.wait_for_device(PRESENCE_CHECK_S):
            return
        raise DeviceUnavailableError(
            f"no {self.device} on {self.keys.prefix}: its liveliness token {self._alive_key!r} is absent "
            "(is the device process, e.g. `cell devices --sim`, running for this cell id and endpoint?)")

    # ---------------------------------------------------------------- requests

    def _request(self, key: str, payload: bytes | None, timeout: float) -> zenoh.Sample:
        """One query, one reply; fails fast if the device vanishes, raises on timeout or error reply."""
        self._require_present()
        replies: queue.SimpleQueue[object] = queue.SimpleQueue()
        self.session.get(key, zenoh.handlers.Callback(replies.put, lambda: replies.put(_DONE)),
                         payload=payload, timeout=timeout, consolidation=zenoh.ConsolidationMode.NONE,
                         encoding=JSON)
        started = time.monotonic()
        deadline = started + timeout + 0.5
        while True:
            try:
                item = replies.get(timeout=_POLL_S)
            except queue.Empty:
                if not self._present:
                    raise DeviceUnavailableError(f"{self.device} went away while {key} was pending "
                                                 "(its liveliness token was withdrawn)") from None
                if time.monotonic() > deadline:
                    raise DeviceUnavailableError(f"{key}: no reply within {timeout:.3f} s") from None
                continue
            if item is _DONE:
                elapsed = time.monotonic() - started
                why = (f"the {self.device} went away (its liveliness token was withdrawn)" if not self._present
                       else "no queryable answered")
                raise DeviceUnavailableError(f"{key}: no reply; the query closed after {elapsed:.3f} s of "
                                             f"{timeout:.3f} s: {why}")
            assert isinstance(item, zenoh.Reply)
            if item.ok is None:
                err = item.err
                text = err.payload.to_string() if err is not None else "unknown error"
                raise DeviceError(f"{key}: zenoh error reply: {text}")
            return item.ok

    def _latest(self, state: _StateSubscriber, key: str) -> dict[str, Any]:
        """The newest sample of a state key as a JSON object (waits for the first after connect).

        Raises DeviceUnavailableError when the device's token is gone: a stale state must not be
        mistaken for the arm's position.
        """
        self._require_present()
        if state.latest is None and not state.arrived.wait(self.timeout):
            raise DeviceUnavailableError(f"no sample on {key} within {self.timeout} s")
        assert state.latest is not None
        try:
            obj = json.loads(state.latest)
        except json.JSONDecodeError as exc:
            raise DeviceError(f"{key}: sample is not JSON: {exc}") from exc
        if not isinstance(obj, dict):
            raise DeviceError(f"{key}: sample is not a JSON object")
        return obj

    def _call(self, key: str, payload: bytes | None, timeout: float | None = None) -> dict[str, Any]:
        """A JSON request whose reply must be ``ok``; ``ok: false`` raises CommandRefusedError."""
        sample = self._request(key, payload, self.timeout if timeout is None else timeout)
        reply = Reply.from_bytes(sample.payload.to_bytes())
        if not reply.ok:
            raise CommandRefusedError(reply.error or f"{key}: refused without a reason")
        return reply.fields



def connect_all(clients: list[ZenohDevice], connected: list[ZenohDevice], wait_s: float, hint: str) -> None:
    """Connect each client and wait up to ``wait_s`` for its device; ConnectionError naming the first absent one.

    Each client is appended to ``connected`` once connected, so the caller closes exactly what was opened
    whatever happens here; ``hint`` ends the error (where the station should be running).
    """
    for client in clients:
        client.connect()
        connected.append(client)
    for client in connected:
        if not client.wait_for_device(wait_s):
            raise ConnectionError(f"no {client.device} on {client.keys.prefix} within {wait_s} s: {hint}")

class _StateSubscriber:
    """Keeps the newest state sample's bytes and when it was sampled; the zenoh callback only stores them.

    ``sampled_ns`` is the publisher's wall-clock stamp (taken before it read the state, see
    :meth:`hal.transport.servers.ArmServer`), or the arrival time for a sample without one.
    """

    def __init__(self) -> None:
        self.latest: bytes | None = None
        self.received_at = 0.0
        self.sampled_ns = 0
        self.count = 0
        self.arrived = threading.Event()
        self._newer = threading.Condition()

    def __call__(self, sample: zenoh.Sample) -> None:
        stamp = read_stamp(sample.attachment)
        with self._newer:
            self.latest = sample.payload.to_bytes()
            self.received_at = time.monotonic()
            self.sampled_ns = stamp[0] if stamp is not None else time.time_ns()
            self.count += 1
            self._newer.notify_all()
        self.arrived.set()

    def wait_sampled_since(self, wall_ns: int, timeout: float) -> bool:
        """Wait up to ``timeout`` s for a sample taken at or after ``wall_ns``; True once there is one."""
        with self._newer:
            return self._newer.wait_for(lambda: self.latest is not None and self.sampled_ns >= wall_ns, timeout)


class ZenohArm(ZenohDevice, SupervisedArm):
    """The arm of a cell over zenoh. ``execute`` blocks until the device replies (motion ended).

    While connected it sends the controller's heartbeat on ``arm/heartbeat`` every
    ``heartbeat_period_s`` (None: no heartbeat), which the arm's watchdog waits for
    (:mod:`hal.transport.heartbeat`); ``heartbeat_sender`` is that sender once connected (fault
    injection pauses it to play a stalled controller).
    """

    def __init__(self, session: zenoh.Session, keys: KeySpace, timeout: float = DEFAULT_TIMEOUT, *,
                 heartbeat_period_s: float | None = DEFAULT_HEARTBEAT_PERIOD_S) -> None:
        super().__init__(session, keys, ARM, timeout)
        if heartbeat_period_s is not None and not heartbeat_period_s > 0:
            raise ValueError(f"heartbeat_period_s: expected a positive number of seconds or None, "
                             f"got {heartbeat_period_s}")
        self._state = _StateSubscriber()
        self._replied: JointState | None = None
        self.heartbeat_period_s = heartbeat_period_s
        self.heartbeat_sender: HeartbeatSender | None = None
        self._executing = 0
        self._stop_detail: str | None = None

    def _declare_subscribers(self) -> None:
        self._subscribers.append(self.session.declare_subscriber(self.keys.arm_state, self._state))
        if self.heartbeat_period_s is not None:
            self.heartbeat_sender = HeartbeatSender(self.session, self.keys, self.heartbeat_period_s).start()

    def close(self) -> None:
        if self.heartbeat_sender is not None:
            self.heartbeat_sender.close()
            self.heartbeat_sender = None
        super().close()

    @property
    def is_executing(self) -> bool:
        """An ``execute`` of this client is waiting for its reply."""
        return self._executing > 0

    @property
    def last_stop_detail(self) -> str | None:
        """What the arm said when it cut the last motion short by itself (protective or emergency
        stop, its watchdog, a fault); None if the last motion completed, was stopped on request or refused."""
        return self._stop_detail

    def read_state(self) -> JointState:
        """The newest ``arm/state`` (waits up to ``timeout`` for the first one after connect).

        Never older than the state the last ``execute`` replied with: a sample published just before
        a motion ended can arrive after the reply (at an infinite time scale a motion takes no wall
        time), and a planner reading it would plan from where the arm was.
        """
        state = JointState.from_json(self._latest(self._state, self.keys.arm_state))
        replied = self._replied
        return replied if replied is not None and state.stamp < replied.stamp else state

    def read_state_since(self, wall_s: float, timeout: float | None = None) -> JointState:
        """The newest ``arm/state``, sampled by the arm at or after ``wall_s`` (``time.time()``).

        What a decision taken after an operator's action must read (the device check after an
        unhold): the newest sample may have been read just before the operator reset the arm, and a
        state stream on a loaded machine can be that much behind. Waits up to ``timeout`` (default the
        client timeout) for such a sample; DeviceUnavailableError if none comes.
        """
        self._require_present()
        wait = self.timeout if timeout is None else timeout
        if not self._state.wait_sampled_since(int(wall_s * 1e9), wait):
            raise DeviceUnavailableError(f"no {self.keys.arm_state} sample taken after the check began "
                                         f"within {wait} s (the state stream stalled)")
        return self.read_state()

    def state_age(self) -> float:
        """Seconds since the last ``arm/state`` sample arrived (inf if none)."""
        return time.monotonic() - self._state.received_at if self._state.count else float("inf")

    def execute(self, trajectory: JointTrajectory, timeout: float | None = None) -> JointState:
        """Send the trajectory and wait for the end of the motion.

        ``timeout`` defaults to the trajectory's duration plus the client timeout (enough at real time
        and faster). Raises CommandRefusedError with the device's reason if refused or stopped.
        """
        self._require_connected()
        wait = trajectory.duration + self.timeout if timeout is None else timeout
        self._executing += 1
        self._stop_detail = None
        try:
            sample = self._request(self.keys.arm_execute, dumps(trajectory.to_json()), wait)
            reply = Reply.from_bytes(sample.payload.to_bytes())
            if not reply.ok:
                error = reply.error or f"{self.keys.arm_execute}: refused without a reason"
                if reply.fields.get("outcome") in ARM_STOP_CAUSES:
                    self._stop_detail = f"the arm reports: {error.split(';')[0]}"
                self._note_refused_state(reply.fields.get("state"))
                raise CommandRefusedError(error)
            fields = reply.fields
        finally:
            self._executing -= 1
        try:
            state = JointState.from_json(fields["state"])
        except (KeyError, TypeError, MessageError) as exc:
            raise DeviceError(f"{self.keys.arm_execute}: reply without a valid state: {exc}") from exc
        self._replied = state
        return state

    def _note_refused_state(self, raw: Any) -> None:
        """A refusal or cut-short motion's reply carries the arm's state then (e.g. in protective stop):
        read_state never shows an older sample, so a guard sees the stop at once, not one stream period later."""
        if raw is None:
            return
        try:
            self._replied = JointState.from_json(raw)
        except (AttributeError, TypeError, MessageError) as exc:
            log.debug("arm/execute refusal with an unreadable state: %s", exc)

    def stop(self) -> None:
        """Ask the arm to stop; returns once the device acknowledged (the arm has halted)."""
        self._require_connected()
        self._call(self.keys.arm_stop, None)

    def reset(self) -> None:
        """Ask the arm to clear its stop or fault; CommandRefusedError with the arm's reason if it will not."""
        self._require_connected()
        fields = self._call(self.keys.arm_reset, None)
        self._note_refused_state(fields.get("state"))  # the next read_state never shows the stop again


class ZenohGripper(ZenohDevice, Gripper):
    """The soft gripper of a cell over zenoh."""

    def __init__(self, session: zenoh.Session, keys: KeySpace, timeout: float = DEFAULT_TIMEOUT) -> None:
        super().__init__(session, keys, GRIPPER, timeout)
        self._state = _StateSubscriber()

    def _declare_subscribers(self) -> None:
        self._subscribers.append(self.session.declare_subscriber(self.keys.gripper_state, self._state))

    def read_state(self) -> GripperState:
        """The newest ``gripper/state`` (waits up to ``timeout`` for the first one after connect)."""
        return GripperState.from_json(self._latest(self._state, self.keys.gripper_state))

    def command(self, command: GripperCommand, timeout: float | None = None) -> GripperState:
        """Send the command, valid for as long as this call waits for its reply (the device drops it after)."""
        self._require_connected()
        wait = self.timeout if timeout is None else timeout
        sent = dataclasses.replace(command, valid_for_s=wait)
        fields = self._call(self.keys.gripper_command, dumps(sent.to_json()), wait)
        try:
            return GripperState.from_json(fields["state"])
        except (KeyError, TypeError, MessageError) as exc:
            raise DeviceError(f"{self.keys.gripper_command}: reply without a valid state: {exc}") from exc


class ZenohCamera(ZenohDevice, Camera):
    """The RGB-D camera of a cell over zenoh; each ``read`` is one ``camera/capture`` query."""

    def __init__(self, session: zenoh.Session, keys: KeySpace, timeout: float = DEFAULT_TIMEOUT) -> None:
        super().__init__(session, keys, CAMERA, timeout)

    def info(self) -> CameraInfo:
        self._require_connected()
        fields = self._call(self.keys.camera_info, None)
        try:
            return CameraInfo.from_json(fields["info"])
        except (KeyError, TypeError, ValueError) as exc:
            raise DeviceError(f"{self.keys.camera_info}: reply without valid info: {exc}") from exc

    def read(self, timeout: float | None = None) -> RgbdFrame:
        """One frame; the request is valid for as long as this call waits (the camera drops it after)."""
        self._require_connected()
        wait = self.timeout if timeout is None else timeout
        request = dumps({"schema": CAPTURE_SCHEMA, "valid_for_s": wait})
        sample = self._request(self.keys.camera_capture, request, wait)
        data = sample.payload.to_bytes()
        if sample.encoding != BYTES:
            reply = Reply.from_bytes(data)
            raise CommandRefusedError(reply.error or "camera/capture: unexpected reply")
        try:
            return decode_frame(data)
        except MessageError as exc:
            raise DeviceError(f"{self.keys.camera_capture}: {exc}") from exc
