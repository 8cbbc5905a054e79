"""Client and server in one process, over a real TCP loopback link between two zenoh sessions."""

from __future__ import annotations

import json
import threading
import time
from typing import TYPE_CHECKING, Any

import numpy as np
import pytest
import zenoh

from hal.interfaces import CommandRefusedError, DeviceNotConnectedError, DeviceUnavailableError
from hal.messages import ArmMode, GripperCommand
from hal.robot import HOME_Q
from hal.sim.hooks import EmptyWorld
from hal.sim.station import SimStation
from hal.transport.clients import ZenohArm
from hal.transport.keys import KeySpace
from tests.waiting import call_within

if TYPE_CHECKING:
    from collections.abc import Callable

    from hal.messages import JointTrajectory
    from tests.hal.transport.helpers import Served

DELTA = (0.3, -0.2, 0.1, 0.0, 0.2, -0.4)


def test_execute_moves_the_arm_and_state_follows(served: Served, ramp: Callable[..., JointTrajectory]) -> None:
    start = served.arm.read_state()
    assert np.allclose(start.q, HOME_Q) and start.mode is ArmMode.IDLE
    final = served.arm.execute(ramp(start.q, DELTA, 2.0))
    target = np.asarray(start.q) + DELTA
    assert np.allclose(final.q, target) and final.mode is ArmMode.IDLE
    assert final.stamp == pytest.approx(2.0, abs=1e-9)  # sim time: ran at infinite scale
    deadline = time.monotonic() + 2.0
    while not np.allclose(served.arm.read_state().q, target) and time.monotonic() < deadline:
        time.sleep(0.005)
    assert np.allclose(served.arm.read_state().q, target)
    (t, q), = served.world.motions
    assert t[0] == 0.0 and t[-1] == pytest.approx(2.0) and np.max(np.diff(t)) <= 0.010 + 1e-12
    assert np.allclose(q[-1], target)


def test_gripper_closes_and_reports_holding_from_the_world(served: Served) -> None:
    state = served.gripper.command(GripperCommand(close=True))
    assert state.closed and state.holding  # RecordingWorld holds whenever closed
    assert served.world.gripper_calls[-1][0] is True
    assert np.allclose(served.world.gripper_calls[-1][1], HOME_Q)
    assert not served.gripper.command(GripperCommand(close=False)).closed
    deadline = time.monotonic() + 2.0
    while served.gripper.read_state().closed and time.monotonic() < deadline:
        time.sleep(0.01)
    assert not served.gripper.read_state().closed


def test_camera_info_and_capture_deliver_the_rendered_frame(served: Served) -> None:
    info = served.camera.info()
    assert (info.intrinsics.width, info.intrinsics.height) == (640, 480)
    color, depth = served.world.render()
    frame = served.camera.read()
    assert frame.color.shape == (480, 640, 3) and frame.depth.shape == (480, 640)
    assert np.array_equal(frame.color, color) and np.array_equal(frame.depth, depth)
    assert served.camera.read().seq == frame.seq + 1


def test_gripper_command_with_bad_pressure_is_refused_and_gripper_still_answers(served: Served) -> None:
    from hal.messages import dumps
    with pytest.raises(CommandRefusedError, match="pressure"):
        served.gripper._call(served.keys.gripper_command,
                             dumps({"schema": GripperCommand.SCHEMA, "close": True, "pressure": 3.0}))
    assert served.world.gripper_calls == []
    assert served.gripper.command(GripperCommand(close=True)).closed


def test_second_execute_while_one_runs_is_refused_and_first_completes(
        served_realtime: Served, ramp: Callable[..., JointTrajectory]) -> None:
    s = served_realtime
    q0 = s.arm.read_state().q
    first = ramp(q0, DELTA, 0.6)
    result: dict[str, object] = {}
    runner = threading.Thread(target=lambda: result.update(state=s.arm.execute(first)))
    runner.start()
    try:
        deadline = time.monotonic() + 2.0
        while s.arm.read_state().mode is not ArmMode.MOVING and time.monotonic() < deadline:
            time.sleep(0.002)
        with pytest.raises(CommandRefusedError, match="already executing"):
            s.arm.execute(ramp(s.arm.read_state().q, DELTA, 0.5))
    finally:
        runner.join(5.0)
    assert np.allclose(result["state"].q, np.asarray(q0) + DELTA)  # type: ignore[attr-defined]
    assert len(s.world.motions) == 1


def test_stop_halts_within_one_control_cycle(served_realtime: Served, ramp: Callable[..., JointTrajectory]) -> None:
    s = served_realtime
    q0 = s.arm.read_state().q
    errors: list[Exception] = []

    def run() -> None:
        try:
            s.arm.execute(ramp(q0, DELTA, 1.0))
        except Exception as exc:
            errors.append(exc)

    runner = threading.Thread(target=run)
    runner.start()
    try:
        time.sleep(0.3)
        s.arm.stop()
        held = s.station.arm.read_state()
    finally:
        runner.join(5.0)
    assert len(errors) == 1 and isinstance(errors[0], CommandRefusedError)
    assert "stopped" in str(errors[0])
    record = s.station.arm.last_motion
    assert record is not None and record.outcome == "stopped" and record.stop_requested_at is not None
    # Nothing executed after the request but at most the cycle it fell in.
    assert record.t[-1] <= record.stop_requested_at + s.station.arm.cycle + 1e-9
    assert record.t[-1] < 1.0  # cut short of the 1 s motion (when depends on the machine's load)
    assert held.mode is ArmMode.STOPPED and np.allclose(held.qd, 0.0)
    assert np.allclose(held.q, record.q[-1])
    # Ready again: the next execute from where it stopped completes.
    assert s.arm.execute(ramp(held.q, (0.0, 0.0, 0.0, 0.0, 0.0, 0.1), 0.1)).mode is ArmMode.IDLE


def test_protective_stop_refuses_execute_until_reset(served: Served, ramp: Callable[..., JointTrajectory]) -> None:
    served.station.arm.protective_stop()
    q = served.arm.read_state().q
    with pytest.raises(CommandRefusedError, match="protective_stop"):
        served.arm.execute(ramp(q, DELTA, 0.5))
    assert served.world.motions == []
    served.station.arm.reset()
    served.arm.execute(ramp(q, DELTA, 0.5))
    assert len(served.world.motions) == 1


def test_an_emergency_stop_is_cleared_over_arm_reset_and_a_refused_reset_says_why(
        served_realtime: Served, ramp: Callable[..., JointTrajectory]) -> None:
    s = served_realtime
    s.station.arm.emergency_stop()
    assert s.arm.read_state_since(time.time(), 5.0).mode is ArmMode.EMERGENCY_STOP
    s.arm.reset()  # the operator's reset, over arm/reset
    assert s.arm.read_state().mode is ArmMode.IDLE  # at once: no older sample shows the stop again
    q = s.arm.read_state().q
    moving = threading.Thread(target=lambda: s.arm.execute(ramp(q, DELTA, 1.0)), daemon=True)
    moving.start()
    deadline = time.monotonic() + 5.0
    while not s.station.arm.is_moving and time.monotonic() < deadline:
        time.sleep(0.002)
    with pytest.raises(CommandRefusedError, match="arm/reset refused: cannot reset while a motion is running"):
        s.arm.reset()
    moving.join(timeout=10.0)
    assert not moving.is_alive() and len(s.world.motions) == 1  # the motion was not disturbed by the refusal


def test_client_misuse_and_absent_device_raise_typed_errors(
        served: Served, ramp: Callable[..., JointTrajectory]) -> None:
    lonely = ZenohArm(served.client_session, KeySpace("nobody"))
    with pytest.raises(DeviceNotConnectedError):
        lonely.read_state()
    lonely.connect()
    try:
        with pytest.raises(DeviceUnavailableError, match="alive/arm"):  # not the motion's 100 s reply
            call_within(lambda: lonely.execute(ramp(HOME_Q, DELTA, 100.0)), "execute to an absent arm")
        with pytest.raises(DeviceUnavailableError):
            call_within(lonely.read_state, "reading an absent arm")
    finally:
        lonely.close()


def test_back_to_back_executes_see_the_arm_where_the_last_one_left_it(
        served: Served, ramp: Callable[..., JointTrajectory]) -> None:
    """At infinite time scale each motion ends at once: the next execute, sent the moment the reply
    arrives, is accepted (the arm is free before its reply leaves) and read_state never shows a
    sample from before the reply, so every trajectory starts where the arm really is."""
    for i in range(30):
        start = served.arm.read_state()
        delta = tuple(0.05 * (-1) ** i for _ in range(6))
        final = served.arm.execute(ramp(start.q, delta, 0.2))
        assert served.arm.read_state().stamp >= final.stamp
        assert np.allclose(served.arm.read_state().q, final.q)


def test_read_state_since_waits_for_a_sample_the_arm_took_after_the_given_time(
        sessions: tuple[zenoh.Session, zenoh.Session]) -> None:
    """A slow state stream (4 Hz) keeps a protective stop in its newest sample for up to 250 ms after a
    reset; ``read_state_since`` answers with the state from after the reset, and names a stalled stream."""
    station = SimStation(EmptyWorld(), state_rate_hz=4.0)
    servers = station.serve(sessions[0], KeySpace("slow"))
    arm = ZenohArm(sessions[1], KeySpace("slow"))
    arm.connect()
    try:
        assert arm.wait_for_device(5.0)
        station.arm.protective_stop()
        deadline = time.monotonic() + 5.0
        while arm.read_state().mode is not ArmMode.PROTECTIVE_STOP and time.monotonic() < deadline:
            time.sleep(0.01)
        assert arm.read_state().mode is ArmMode.PROTECTIVE_STOP
        station.arm.reset()
        assert arm.read_state_since(time.time(), timeout=5.0).mode is ArmMode.IDLE
        with pytest.raises(DeviceUnavailableError, match="stalled"):
            arm.read_state_since(time.time() + 60.0, timeout=0.1)
    finally:
        arm.close()
        servers.close()
        station.close()


def test_gripper_state_keeps_publishing_while_the_fingers_settle(served_realtime: Served) -> None:
    s = served_realtime
    stamps: list[float] = []
    subscriber = s.client_session.declare_subscriber(s.keys.gripper_state, lambda _: stamps.append(time.monotonic()))
    try:
        s.gripper.read_state()  # the stream is up
        sent = time.monotonic()
        s.gripper.command(GripperCommand(close=True))  # settles 0.3 s (real time)
        replied = time.monotonic()
    finally:
        subscriber.undeclare()
    during = [t for t in stamps if sent < t < replied]
    assert len(during) >= 3, f"{len(during)} gripper/state samples during a {replied - sent:.2f} s command (50 Hz)"


def test_gripper_commands_whose_senders_gave_up_are_dropped_not_run(served_realtime: Served) -> None:
    s = served_realtime
    impatient = json.dumps({"schema": GripperCommand.SCHEMA, "close": True, "valid_for_s": 0.1}).encode()
    for _ in range(20):  # twenty callers that wait 0.1 s each for a command that settles 0.3 s
        s.client_session.get(s.keys.gripper_command, payload=impatient, timeout=0.1)
    state = s.gripper.command(GripperCommand(close=False), timeout=10.0)  # a patient caller behind them
    assert state.closed is False
    assert len(s.world.gripper_calls) <= 3  # the first impatient one (maybe two) ran; the rest were dropped


def test_captures_whose_senders_gave_up_are_dropped_not_rendered(served: Served) -> None:
    s = served
    rendered: list[int] = []
    read = s.station.camera.read

    def counted(timeout: float | None = None) -> Any:  # a render that takes 50 ms, as a real frame may
        rendered.append(1)
        time.sleep(0.05)
        return read(timeout)

    s.station.camera.read = counted  # type: ignore[method-assign]
    impatient = json.dumps({"schema": "shoepack.camera_capture/1", "valid_for_s": 0.05}).encode()
    for _ in range(50):  # each render takes longer than these callers wait
        s.client_session.get(s.keys.camera_capture, payload=impatient, timeout=0.05)
    frame = s.camera.read(timeout=10.0)  # a patient caller behind them gets its frame
    assert frame.depth.shape == (480, 640)
    assert len(rendered) <= 5, f"{len(rendered)} of 51 captures rendered"  # the flood was dropped, not rendered
    bad = json.dumps({"schema": "shoepack.camera_capture/1", "valid_for_s": "soon"}).encode()
    (reply,) = list(s.client_session.get(s.keys.camera_capture, payload=bad, timeout=5.0))
    assert reply.ok is not None and b"camera/capture refused: valid_for_s: expected a number" in reply.ok.payload.to_bytes()
