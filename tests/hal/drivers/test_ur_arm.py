"""The UR5e driver against a fake UR controller that the real ur_rtde clients talk to (tests/hal/drivers/fake_ur.py).

Nothing of ours is mocked: the driver's worker process builds the real RTDEReceiveInterface,
RTDEIOInterface, RTDEControlInterface and DashboardClient against the fake on 127.0.0.2, streams servoJ
through the RTDE registers, and reads the robot's safety state back. What the fake's arm did is read from
its control socket, never from the driver.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator

import numpy as np
import pytest

from hal.drivers.ur_arm import URArm
from hal.drivers.ur_config import URArmConfig
from hal.drivers.ur_link import WrongRobotError
from hal.interfaces import CommandRefusedError, DeviceUnavailableError
from hal.messages import ArmMode, JointTrajectory, TrajectoryPoint
from hal.trajectory_limits import START_TOLERANCE
from skills.trajectory import plan_joint_move
from tests.hal.drivers.fake_ur_fixture import FAKE_HOST, FakeUR, require_ur_rtde
from tests.waiting import wait_until

pytestmark = pytest.mark.usefixtures("ur_rtde_available")

FakeFactory = Callable[..., FakeUR]


@pytest.fixture
def ur_rtde_available() -> None:
    require_ur_rtde()


def _config(**overrides: object) -> URArmConfig:
    values: dict[str, object] = {"host": FAKE_HOST, "connect_timeout_s": 20.0, "watchdog_s": 0.5}
    values.update(overrides)
    return URArmConfig(**values)  # type: ignore[arg-type]


@pytest.fixture
def arm_on(fake_ur_factory: FakeFactory) -> Iterator[Callable[..., tuple[URArm, FakeUR]]]:
    """``arm_on(*fake_args, **config) -> (arm, fake)``: a connected URArm on a fresh fake; both closed at teardown."""
    arms: list[URArm] = []

    def start(*fake_args: str, **config: object) -> tuple[URArm, FakeUR]:
        fake = fake_ur_factory(*fake_args)
        arm = URArm(_config(**config))
        arms.append(arm)
        arm.connect()
        return arm, fake

    yield start
    for arm in arms:
        arm.close()


def _feed_heartbeats(arm: URArm, stop: threading.Event) -> threading.Thread:
    """What the ArmServer does with the controller's heartbeats, every 0.05 s until ``stop``."""
    def loop() -> None:
        while not stop.wait(0.05):
            arm.heartbeat()
    thread = threading.Thread(target=loop, daemon=True)
    thread.start()
    return thread


def _move(arm: URArm, delta: float, speed_scale: float = 0.5) -> JointTrajectory:
    q0 = np.array(arm.read_state().q)
    return plan_joint_move(q0, q0 + np.array([delta, -delta / 2, delta / 2, 0.0, delta, 0.0]),
                           speed_scale=speed_scale)


def _interrupted(arm: URArm, fake: FakeUR, interrupt: Callable[[], object], *,
                 join_s: float = 30.0) -> BaseException | None:
    """Start a long motion (heartbeats fed), call ``interrupt`` once the fake arm moves; what the execute raised."""
    q0 = np.array(arm.read_state().q)
    result: list[BaseException | None] = []

    def run() -> None:
        try:
            arm.execute(_move(arm, 0.8, speed_scale=0.2))
            result.append(None)
        except BaseException as exc:
            result.append(exc)

    beats = threading.Event()
    _feed_heartbeats(arm, beats)
    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    try:
        _wait_moving(fake, q0)
        interrupt()
        thread.join(join_s)
    finally:
        beats.set()
    assert not thread.is_alive(), "the execute did not return after the interruption"
    return result[0]


def _wait_moving(fake: FakeUR, q0: np.ndarray) -> None:
    wait_until(lambda: np.max(np.abs(np.array(fake.status()["q"]) - q0)) >= 0.01, "the fake arm starts moving")


def test_connect_reads_the_robots_state_and_identity(arm_on: Callable[..., tuple[URArm, FakeUR]]) -> None:
    arm, fake = arm_on("--serial", "20235500042", serial="20235500042")
    state = arm.read_state()
    assert np.allclose(state.q, fake.status()["q"], atol=1e-6)
    assert state.mode is ArmMode.IDLE and arm.device_present()
    assert arm.link.identity is not None and arm.link.identity.serial == "20235500042"
    first = state.stamp
    time.sleep(0.1)
    assert arm.read_state().stamp > first  # streamed at the RTDE rate, the robot's own clock


def test_a_trajectory_is_streamed_with_servoj_and_ends_where_it_was_planned(
        arm_on: Callable[..., tuple[URArm, FakeUR]]) -> None:
    arm, fake = arm_on()
    traj = _move(arm, 0.3)
    stop = threading.Event()
    _feed_heartbeats(arm, stop)
    try:
        final = arm.execute(traj)
    finally:
        stop.set()
    target = np.array(traj.points[-1].q)
    status = fake.status()
    assert np.allclose(status["q"], target, atol=START_TOLERANCE / 2)  # a skill's next segment starts there
    assert np.allclose(final.q, target, atol=START_TOLERANCE / 2) and final.mode is ArmMode.IDLE
    assert status["commands"].get("servoJ", 0) >= 0.8 * traj.duration * 500  # one target per 2 ms cycle
    assert status["commands"].get("servoStop", 0) >= 1


def test_a_motion_reports_the_force_its_flange_felt_beyond_what_it_felt_at_the_start(
        arm_on: Callable[..., tuple[URArm, FakeUR]]) -> None:
    """What a push felt: the largest change of actual_TCP_force during the motion (a constant offset is not).

    The contact is set while a slow motion runs; a machine so loaded that the motion's last cycle came
    before the contact reached the driver tries again (at most 3 times), so no timing is assumed.
    """
    arm, fake = arm_on()
    offset = (0.0, 0.0, -9.0, 0.0, 0.0, 0.0)  # a tool's weight: there before the motion, not a contact
    fake.set_wrench(offset)
    wait_until(lambda: _force_seen(arm, offset), "the robot's TCP force reaching the driver")
    stop = threading.Event()
    _feed_heartbeats(arm, stop)
    try:
        assert arm.execute(_move(arm, 0.2)).contact_force_n == pytest.approx(0.0, abs=1e-6)
        contact = (3.0, 4.0, -9.0, 0.0, 0.0, 0.0)  # the finger meets the shoe: 5 N more
        tries: list[float | None] = []
        for attempt in range(3):
            felt = _contact_during_a_motion(arm, fake, 0.4 if attempt % 2 == 0 else -0.4, offset, contact)
            tries.append(felt)
            if felt:  # 0.0 or None: the motion's last cycle came before the contact (a loaded machine)
                assert felt == pytest.approx(5.0, abs=1e-6)
                return
        pytest.fail(f"no motion reported the contact set while it ran (3 tries: {tries})")
    finally:
        stop.set()


def _contact_during_a_motion(arm: URArm, fake: FakeUR, delta: float, offset: tuple[float, ...],
                             contact: tuple[float, ...]) -> float | None:
    """The motion's contact_force_n when ``contact`` reached the driver while it moved; None if it ended first."""
    fake.set_wrench(offset)
    wait_until(lambda: _force_seen(arm, offset), "the offset back at the driver")
    q0 = np.array(arm.read_state().q)
    result: list[float | None] = []
    thread = threading.Thread(target=lambda: result.append(
        arm.execute(_move(arm, delta, speed_scale=0.15)).contact_force_n))
    thread.start()
    _wait_moving(fake, q0)
    fake.set_wrench(contact)
    wait_until(lambda: _force_seen(arm, contact) or not thread.is_alive(), "the contact reaching the driver")
    felt_while_moving = thread.is_alive()
    thread.join(timeout=60)
    assert not thread.is_alive(), "the motion did not end"
    return result[0] if felt_while_moving else None


def _force_seen(arm: URArm, wrench: tuple[float, ...]) -> bool:
    seen = arm.read_state().wrench
    return seen is not None and np.allclose(seen, wrench)


@pytest.mark.parametrize(("config", "make", "reason"), [
    ({"speed_fraction": 0.3}, lambda arm: _move(arm, 0.6, speed_scale=1.0), "over the station's limit"),
    ({"workspace_min": (-0.9, -0.3, -0.02)}, lambda arm: _move(arm, 0.3), "outside the station's workspace"),
    ({}, lambda arm: JointTrajectory([TrajectoryPoint(0.0, tuple(np.array(arm.read_state().q) + 0.1)),
                                      TrajectoryPoint(1.0, tuple(np.array(arm.read_state().q) + 0.2))]),
     "away from the arm's current position"),
], ids=["too-fast", "outside-workspace", "not-from-here"])
def test_a_trajectory_failing_a_station_limit_is_refused_before_anything_is_sent(
        arm_on: Callable[..., tuple[URArm, FakeUR]], config: dict[str, object],
        make: Callable[[URArm], JointTrajectory], reason: str) -> None:
    arm, fake = arm_on(**config)
    q_before = fake.status()["q"]
    with pytest.raises(CommandRefusedError, match="trajectory refused") as refused:
        arm.execute(make(arm))
    assert reason in str(refused.value)
    status = fake.status()
    assert status["commands"].get("servoJ", 0) == 0 and status["q"] == q_before
    assert arm.read_state().mode is ArmMode.IDLE


def test_stop_halts_the_arm_mid_motion_and_it_stays_still(arm_on: Callable[..., tuple[URArm, FakeUR]]) -> None:
    arm, fake = arm_on()
    q0 = np.array(arm.read_state().q)
    outcome = _interrupted(arm, fake, arm.stop)
    assert isinstance(outcome, CommandRefusedError) and "stopped" in str(outcome)
    held = np.array(fake.status()["q"])
    assert 0.01 < np.max(np.abs(held - q0)) < 0.8  # cut short, well before the end of the move
    time.sleep(0.2)
    assert np.allclose(fake.status()["q"], held, atol=1e-4)  # stopped means stopped
    assert arm.read_state().mode is ArmMode.STOPPED
    arm.execute(plan_joint_move(np.array(arm.read_state().q), q0, speed_scale=0.5))  # the next motion is accepted


def test_a_protective_stop_raised_by_the_robot_ends_the_motion_and_needs_a_reset(
        arm_on: Callable[..., tuple[URArm, FakeUR]]) -> None:
    arm, fake = arm_on()
    outcome = _interrupted(arm, fake, fake.protective_stop)
    assert isinstance(outcome, CommandRefusedError) and "protective stop" in str(outcome)
    assert arm.read_state().mode is ArmMode.PROTECTIVE_STOP
    assert arm.last_stop_cause == "protective_stop"
    with pytest.raises(CommandRefusedError, match="refused until reset"):
        arm.execute(_move(arm, 0.1))
    arm.reset()
    assert arm.read_state().mode is ArmMode.IDLE
    sent = fake.status()["commands"].get("servoJ", 0)
    time.sleep(0.2)
    assert fake.status()["commands"].get("servoJ", 0) == sent  # nothing resumed on its own
    beats = threading.Event()
    _feed_heartbeats(arm, beats)
    try:
        arm.execute(_move(arm, 0.1))
    finally:
        beats.set()


def test_an_emergency_stop_refuses_reset_until_the_button_is_released(
        arm_on: Callable[..., tuple[URArm, FakeUR]]) -> None:
    arm, fake = arm_on()
    fake.emergency_stop(True)
    _wait_mode(arm, ArmMode.EMERGENCY_STOP)
    with pytest.raises(CommandRefusedError, match="release the button"):
        arm.reset()
    fake.emergency_stop(False)
    _wait_mode(arm, ArmMode.PROTECTIVE_STOP, ArmMode.IDLE, ArmMode.FAULT)
    arm.reset()
    assert arm.read_state().mode is ArmMode.IDLE


def _wait_mode(arm: URArm, *modes: ArmMode) -> None:
    wait_until(lambda: arm.read_state().mode in modes, f"the arm's mode becomes one of {modes}")


def _wait_absent(arm: URArm) -> None:
    wait_until(lambda: not arm.device_present(), "the arm reads as absent after its link died")


def test_a_silent_controller_stops_the_motion_by_the_watchdog(arm_on: Callable[..., tuple[URArm, FakeUR]]) -> None:
    arm, fake = arm_on(watchdog_s=0.2, speed_fraction=0.4)
    q0 = np.array(arm.read_state().q)
    with pytest.raises(CommandRefusedError, match="watchdog"):
        arm.execute(_move(arm, 0.8, speed_scale=0.2))  # no heartbeat at all during the motion
    assert arm.last_stop_cause == "watchdog" and arm.read_state().mode is ArmMode.PROTECTIVE_STOP
    assert np.max(np.abs(np.array(fake.status()["q"]) - q0)) > 0.0
    arm.reset()
    assert arm.read_state().mode is ArmMode.IDLE


def test_the_robots_own_watchdog_stops_its_program_when_the_link_process_dies(
        arm_on: Callable[..., tuple[URArm, FakeUR]]) -> None:
    arm, fake = arm_on(watchdog_s=0.2, speed_fraction=0.4)
    assert fake.status()["program_running"]
    arm.link._process.kill()  # the device server's worker is gone: nobody kicks the robot's watchdog
    wait_until(lambda: not fake.status()["program_running"], "the robot's RTDE watchdog stops the program")
    assert fake.status()["watchdog_fired"]
    _wait_mode(arm, ArmMode.FAULT)
    _wait_absent(arm)


def test_the_fake_killed_mid_motion_is_a_fault_and_reset_reconnects_without_moving(
        arm_on: Callable[..., tuple[URArm, FakeUR]], fake_ur_factory: FakeFactory) -> None:
    arm, fake = arm_on()
    assert isinstance(_interrupted(arm, fake, fake.kill), CommandRefusedError)
    _wait_mode(arm, ArmMode.FAULT)
    _wait_absent(arm)
    with pytest.raises(CommandRefusedError, match="refused until reset"):
        arm.execute(_move(arm, 0.1))
    with pytest.raises(CommandRefusedError, match="still unreachable"):
        arm.reset()
    back = fake_ur_factory()
    arm.reset()
    assert arm.read_state().mode is ArmMode.IDLE and arm.device_present()
    time.sleep(0.2)
    assert back.status()["commands"].get("servoJ", 0) == 0  # the cut motion is never resumed


def test_a_dropped_link_is_a_fault_until_reset_reconnects(arm_on: Callable[..., tuple[URArm, FakeUR]]) -> None:
    arm, fake = arm_on()
    before = fake.status()["connections_total"]["30004"]
    fake.drop_clients()  # every connection reset; the robot itself runs on
    _wait_mode(arm, ArmMode.FAULT)
    _wait_absent(arm)
    with pytest.raises(CommandRefusedError, match="refused until reset"):
        arm.execute(_move(arm, 0.1))
    arm.reset()
    assert arm.read_state().mode is ArmMode.IDLE and arm.device_present()
    assert fake.status()["connections_total"]["30004"] > before  # a new link, not ur_rtde's own reconnect
    stop = threading.Event()
    _feed_heartbeats(arm, stop)
    try:
        arm.execute(_move(arm, 0.1))
    finally:
        stop.set()


def test_a_robot_whose_ports_accept_and_never_answer_does_not_freeze_the_process(
        fake_ur_factory: FakeFactory) -> None:
    fake_ur_factory("--mute")
    ticks = 0
    done = threading.Event()

    def tick() -> None:
        nonlocal ticks
        while not done.wait(0.01):
            ticks += 1
    ticker = threading.Thread(target=tick, daemon=True)
    ticker.start()
    arm = URArm(_config(probe_timeout_s=1.0))
    try:
        with pytest.raises(DeviceUnavailableError, match="did not answer within 1 s"):
            arm.connect()
    finally:
        done.set()
        ticker.join(2.0)
        arm.close()
    assert ticks > 10  # this process's threads ran all along


def test_a_wrong_serial_number_is_refused(fake_ur_factory: FakeFactory) -> None:
    fake_ur_factory("--serial", "20235500001")
    arm = URArm(_config(serial="20235599999"))
    with pytest.raises(WrongRobotError, match=r"'20235500001'.*'20235599999'"):
        arm.connect()
    assert not arm.is_connected and not arm.link.is_open
