"""Simulated arm, gripper, camera and clock, used directly (no zenoh)."""

from __future__ import annotations

import math
import threading
import time
from typing import TYPE_CHECKING

import numpy as np
import pytest
from numpy.typing import NDArray

from hal.interfaces import (
    CommandRefusedError,
    DeviceAlreadyConnectedError,
    DeviceError,
    DeviceNotConnectedError,
    SupervisedArm,
    WatchdogArm,
)
from hal.messages import ArmMode, GripperCommand, JointTrajectory
from hal.robot import HOME_Q, default_robot
from hal.sim.clock import SimClock
from hal.sim.devices import SimArm, SimCamera, SimGripper
from hal.sim.hooks import EmptyWorld
from hal.sim.station import SimStation
from hal.trajectory_sampling import sample_trajectory

if TYPE_CHECKING:
    from collections.abc import Callable

    from tests.hal.helpers import RecordingWorld

DELTA = (0.4, -0.3, 0.2, 0.1, -0.2, 0.5)


@pytest.fixture
def make_arm(recording_world: type[RecordingWorld]) -> Callable[..., tuple[SimArm, RecordingWorld]]:
    """``make_arm(time_scale=inf, **kw)``: a connected simulated arm over a fresh recording world."""

    def make(time_scale: float = math.inf, **kw: object) -> tuple[SimArm, RecordingWorld]:
        world = recording_world()
        arm = SimArm(default_robot(), world, SimClock(time_scale), **kw)  # type: ignore[arg-type]
        arm.connect()
        return arm, world

    return make


def run_in_thread(arm: SimArm, traj: JointTrajectory) -> tuple[threading.Thread, list[object]]:
    out: list[object] = []

    def run() -> None:
        try:
            out.append(arm.execute(traj))
        except Exception as exc:
            out.append(exc)

    thread = threading.Thread(target=run)
    thread.start()
    deadline = time.monotonic() + 2.0
    while arm.mode is not ArmMode.MOVING and time.monotonic() < deadline:
        time.sleep(0.001)
    return thread, out


# ------------------------------------------------------------------------------------------- clock


class WallClock:
    """The wall clock the simulated clock reads (``hal.sim.clock.time``), moved only by the sleeps asked of it.

    What the simulator asks of the wall clock is then exact, whatever the machine's load.
    """

    def __init__(self) -> None:
        self.t = 0.0
        self.slept = 0.0

    def monotonic(self) -> float:
        return self.t

    def sleep(self, seconds: float) -> None:
        step = max(seconds, 1e-9)  # a wall clock always moves: a sleep shorter than its float step still passes time
        self.t += step
        self.slept += step


@pytest.fixture
def wall(monkeypatch: pytest.MonkeyPatch) -> WallClock:
    clock = WallClock()
    monkeypatch.setattr("hal.sim.clock.time", clock)
    return clock


def test_clock_at_infinite_scale_never_sleeps_and_advances_by_waits(wall: WallClock) -> None:
    clock = SimClock(math.inf)
    clock.sleep(100.0)
    clock.sleep_until(50.0)  # in the past: no change
    assert clock.now() == 100.0 and wall.slept == 0.0


def test_clock_at_finite_scale_follows_the_wall_clock(wall: WallClock) -> None:
    clock = SimClock(10.0)
    clock.sleep(0.5)  # 0.05 s of wall time
    assert wall.slept == pytest.approx(0.05) and clock.now() == pytest.approx(0.5)
    assert clock.real_seconds(1.0) == pytest.approx(0.1)


@pytest.mark.parametrize("scale", [0, -1.0, float("nan"), True])
def test_clock_refuses_bad_scales(scale: float) -> None:
    with pytest.raises(ValueError, match="time_scale"):
        SimClock(scale)


# --------------------------------------------------------------------------------------------- arm


def test_sampling_hits_waypoints_and_uses_given_velocities() -> None:
    t = np.array([0.0, 1.0, 2.0])
    q = np.array([np.zeros(6), np.full(6, 0.5), np.full(6, 1.0)])
    qd = np.array([np.zeros(6), np.full(6, 0.6), np.zeros(6)])
    hermite = JointTrajectory.from_arrays(t, q, qd)
    pos, vel = sample_trajectory(hermite, t)
    assert np.allclose(pos, q) and np.allclose(vel, qd)
    linear = JointTrajectory.from_arrays(t, q)
    pos, vel = sample_trajectory(linear, np.array([0.5, 1.5]))
    assert np.allclose(pos, [[0.25] * 6, [0.75] * 6]) and np.allclose(vel, 0.5)


def test_execute_reports_dense_samples_of_the_executed_motion(
        make_arm: Callable[..., tuple[SimArm, RecordingWorld]], ramp: Callable[..., JointTrajectory]) -> None:
    arm, world = make_arm()
    final = arm.execute(ramp(HOME_Q, DELTA, 1.3, n=4))
    assert np.allclose(final.q, np.asarray(HOME_Q) + DELTA) and final.mode is ArmMode.IDLE
    assert final.stamp == pytest.approx(1.3)
    (t, q), = world.motions
    assert t[0] == 0.0 and t[-1] == pytest.approx(1.3) and np.all(np.diff(t) > 0)
    assert np.max(np.diff(t)) <= arm.cycle + 1e-12 <= 0.010
    assert np.allclose(q[0], HOME_Q) and np.allclose(q[-1], final.q)
    expected, _ = sample_trajectory(ramp(HOME_Q, DELTA, 1.3, n=4), t)
    assert np.allclose(q, expected)


def test_time_scale_sets_the_wall_time_of_a_motion(
        make_arm: Callable[..., tuple[SimArm, RecordingWorld]], ramp: Callable[..., JointTrajectory],
        wall: WallClock) -> None:
    fast, _ = make_arm(math.inf)
    fast.execute(ramp(HOME_Q, DELTA, 100.0))
    assert wall.slept == 0.0  # at infinite scale a 100 s motion waits for nothing
    real, _ = make_arm(1.0)
    real.execute(ramp(HOME_Q, DELTA, 0.25))
    assert wall.slept == pytest.approx(0.25, abs=0.011)  # real time: the motion takes its duration (to a cycle)


def test_stop_takes_effect_within_one_cycle_and_leaves_the_arm_ready(
        make_arm: Callable[..., tuple[SimArm, RecordingWorld]], ramp: Callable[..., JointTrajectory]) -> None:
    arm, world = make_arm(1.0)
    thread, out = run_in_thread(arm, ramp(HOME_Q, DELTA, 1.0))
    time.sleep(0.2)
    arm.stop()
    halted_on_return = arm.read_state()  # stop returns once the arm has halted
    thread.join(5.0)
    assert isinstance(out[0], CommandRefusedError) and "stopped" in str(out[0])
    record = arm.last_motion
    assert record is not None and record.stop_requested_at is not None
    assert record.t[-1] <= record.stop_requested_at + arm.cycle + 1e-9
    assert np.allclose(halted_on_return.qd, 0.0) and halted_on_return.mode is ArmMode.STOPPED
    state = arm.read_state()
    assert state.mode is ArmMode.STOPPED and np.allclose(state.q, record.q[-1]) and np.allclose(state.qd, 0)
    assert len(world.motions) == 1 and np.allclose(world.motions[0][1][-1], state.q)
    arm.execute(ramp(state.q, (0.0,) * 5 + (0.1,), 0.05))
    assert arm.mode is ArmMode.IDLE


def test_second_execute_is_refused_while_moving(
        make_arm: Callable[..., tuple[SimArm, RecordingWorld]], ramp: Callable[..., JointTrajectory]) -> None:
    arm, world = make_arm(1.0)
    thread, out = run_in_thread(arm, ramp(HOME_Q, DELTA, 0.4))
    with pytest.raises(CommandRefusedError, match="already executing"):
        arm.execute(ramp(arm.read_state().q, DELTA, 0.4))
    thread.join(5.0)
    assert np.allclose(out[0].q, np.asarray(HOME_Q) + DELTA)  # type: ignore[attr-defined]
    assert len(world.motions) == 1


@pytest.mark.parametrize("inject,mode", [("protective_stop", ArmMode.PROTECTIVE_STOP),
                                         ("emergency_stop", ArmMode.EMERGENCY_STOP),
                                         ("fault", ArmMode.FAULT)])
def test_injected_stops_cut_the_motion_and_need_a_reset(
        inject: str, mode: ArmMode, make_arm: Callable[..., tuple[SimArm, RecordingWorld]],
        ramp: Callable[..., JointTrajectory]) -> None:
    arm, world = make_arm(1.0)
    thread, out = run_in_thread(arm, ramp(HOME_Q, DELTA, 1.0))
    time.sleep(0.1)
    getattr(arm, inject)()
    thread.join(5.0)
    assert isinstance(out[0], CommandRefusedError) and arm.mode is mode
    q = arm.read_state().q
    with pytest.raises(CommandRefusedError, match="until reset"):
        arm.execute(ramp(q, DELTA, 0.1))
    assert len(world.motions) == 1
    arm.reset()
    arm.execute(ramp(q, (0.0,) * 5 + (0.1,), 0.05))
    assert arm.mode is ArmMode.IDLE


def test_emergency_stop_is_not_downgraded_by_a_later_protective_stop(
        make_arm: Callable[..., tuple[SimArm, RecordingWorld]]) -> None:
    arm, _ = make_arm()
    arm.emergency_stop()
    arm.protective_stop()
    assert arm.mode is ArmMode.EMERGENCY_STOP


def test_watchdog_makes_a_protective_stop_without_heartbeats(
        make_arm: Callable[..., tuple[SimArm, RecordingWorld]], ramp: Callable[..., JointTrajectory]) -> None:
    arm, world = make_arm(1.0, watchdog_s=0.1)  # real time: the watchdog counts wall-clock seconds
    with pytest.raises(CommandRefusedError, match="watchdog"):
        arm.execute(ramp(HOME_Q, DELTA, 2.0))
    assert arm.mode is ArmMode.PROTECTIVE_STOP
    assert arm.last_stop_detail is not None and "watchdog" in arm.last_stop_detail
    assert arm.last_stop_cause == "watchdog"  # what the arm server reports as the reply's outcome
    (t, _), = world.motions
    assert 0.1 - 2 * arm.cycle <= t[-1] < 2.0  # stopped once the silence passed 0.1 s, before the 2 s end
    with pytest.raises(CommandRefusedError, match="until reset"):
        arm.execute(ramp(arm.read_state().q, DELTA, 0.1))


def test_watchdog_lets_a_motion_with_heartbeats_finish(
        make_arm: Callable[..., tuple[SimArm, RecordingWorld]], ramp: Callable[..., JointTrajectory]) -> None:
    arm, _ = make_arm(1.0, watchdog_s=0.25)
    running = threading.Event()
    running.set()

    def beat() -> None:
        while running.is_set():
            arm.heartbeat()
            time.sleep(0.01)

    beater = threading.Thread(target=beat)
    beater.start()
    try:
        final = arm.execute(ramp(HOME_Q, DELTA, 0.4))
    finally:
        running.clear()
        beater.join(2.0)
    assert final.mode is ArmMode.IDLE and arm.heartbeats > 0 and arm.last_stop_detail is None
    assert arm.last_stop_cause is None


def test_the_sim_arm_declares_both_sides_of_its_supervision(
        make_arm: Callable[..., tuple[SimArm, RecordingWorld]]) -> None:
    """The runtime and the arm server find these by type (hal.interfaces), never by probing attributes."""
    arm, _ = make_arm(math.inf)
    assert isinstance(arm, SupervisedArm) and isinstance(arm, WatchdogArm)
    assert arm.read_state_since(time.time() + 60.0, timeout=0.0).q == arm.read_state().q  # read directly: current
    assert arm.device_present() and not arm.is_executing
    arm.close()
    assert not arm.device_present()


def test_the_watchdog_counts_real_time_so_a_fast_simulation_does_not_trip_it(
        make_arm: Callable[..., tuple[SimArm, RecordingWorld]], ramp: Callable[..., JointTrajectory]) -> None:
    arm, _ = make_arm(math.inf, watchdog_s=0.25)
    final = arm.execute(ramp(HOME_Q, DELTA, 5.0))  # 5 sim seconds in a few real milliseconds
    assert final.mode is ArmMode.IDLE


def test_lifecycle_misuse_raises_typed_errors() -> None:
    arm = SimArm(default_robot(), EmptyWorld(), SimClock())
    with pytest.raises(DeviceNotConnectedError):
        arm.read_state()
    arm.connect()
    with pytest.raises(DeviceAlreadyConnectedError):
        arm.connect()
    arm.close()
    arm.close()
    assert not arm.is_connected
    with pytest.raises(ValueError, match="q0"):
        SimArm(default_robot(), EmptyWorld(), SimClock(), q0=(0.0, 0.0, 4.0, 0.0, 0.0, 0.0))


# --------------------------------------------------------------------------------- gripper, camera


def test_gripper_asks_the_world_at_the_arm_pose_and_takes_settle_time(
        make_arm: Callable[..., tuple[SimArm, RecordingWorld]]) -> None:
    arm, world = make_arm()
    with SimGripper(world, arm, settle_s=0.4) as gripper:
        t0 = arm.clock.now()
        state = gripper.command(GripperCommand(close=True))
        assert state.closed and state.holding and arm.clock.now() - t0 == pytest.approx(0.4)
        assert world.gripper_calls[0][0] is True and np.allclose(world.gripper_calls[0][1], HOME_Q)
        assert gripper.read_state().holding
        assert not gripper.command(GripperCommand(close=False)).holding


class _WrongSizeWorld(EmptyWorld):
    def render(self) -> tuple[NDArray[np.uint8], NDArray[np.uint16]]:
        return np.zeros((10, 10, 3), np.uint8), np.zeros((10, 10), np.uint16)


def test_camera_serves_rendered_frames_and_names_a_wrong_renderer() -> None:
    world = EmptyWorld()
    with SimCamera(world) as camera:
        frame = camera.read()
        assert frame.color.shape == (480, 640, 3) and np.array_equal(frame.depth, world.render()[1])
        assert camera.read().seq == frame.seq + 1
        assert camera.info().intrinsics.width == 640
    with SimCamera(_WrongSizeWorld()) as camera, pytest.raises(DeviceError, match="does not fit"):
        camera.read()


def test_station_bundles_connected_devices_on_one_clock(
        recording_world: type[RecordingWorld], ramp: Callable[..., JointTrajectory]) -> None:
    world = recording_world()
    with SimStation(world) as station:
        assert station.arm.is_connected and station.gripper.is_connected and station.camera.is_connected
        station.arm.execute(ramp(HOME_Q, DELTA, 0.5))
        station.gripper.command(GripperCommand(close=True))
        assert station.camera.read().stamp == pytest.approx(0.5 + station.gripper.settle_s)
        assert len(world.motions) == 1 and np.allclose(world.gripper_calls[0][1], np.asarray(HOME_Q) + DELTA)
    assert not station.arm.is_connected
