"""The executor on the simulated arm: success, postcondition, a moved arm, cancel (blocking and polled)."""

from __future__ import annotations

import math
import threading
import time
from typing import TYPE_CHECKING

import numpy as np

from domain.scene import ShoeState, VisibleSide
from hal.interfaces import Arm
from hal.messages import JointState, JointTrajectory
from hal.robot import HOME_Q, default_robot
from hal.sim.clock import SimClock
from hal.sim.devices import SimArm, SimGripper
from hal.sim.hooks import EmptyWorld
from skills.executor import PlanExecution, execute_plan
from skills.place import plan_place_first
from skills.plan import ArmMotion, MotionPlan
from skills.results import SkillStatus
from skills.trajectory import joint_move_segment

if TYPE_CHECKING:
    from collections.abc import Callable

    from domain.perceived import PerceivedShoe
    from domain.scene import ShoeInScene
    from skills.plan import SkillContext

    SceneContext = Callable[..., tuple[SkillContext, tuple[PerceivedShoe, ...]]]

ROBOT = default_robot()
HOME = np.array(HOME_Q)


def _devices(time_scale: float = math.inf) -> tuple[SimArm, SimGripper]:
    world = EmptyWorld()
    arm = SimArm(ROBOT, world, SimClock(time_scale))
    arm.connect()
    gripper = SimGripper(world, arm, settle_s=0.0)
    gripper.connect()
    return arm, gripper


def _move_plan(q0: np.ndarray, q1: np.ndarray) -> MotionPlan:
    seg = joint_move_segment(q0, q1)
    return MotionPlan("move", (ArmMotion(seg, "move"),), "moved", seg.duration)


def test_a_motion_plan_runs_to_success() -> None:
    arm, gripper = _devices()
    target = HOME + np.array([0.3, -0.1, 0.2, 0.0, 0.1, 0.5])
    result = execute_plan(_move_plan(HOME, target), arm, gripper)
    assert result.ok and result.status is SkillStatus.SUCCESS
    assert np.allclose(arm.read_state().q, target, atol=1e-6)
    assert result.robot_time_s > 0


def test_a_grasp_that_holds_nothing_ends_the_plan(
        context: SceneContext, shoe_in_scene: Callable[..., ShoeInScene]) -> None:
    arm, gripper = _devices()  # the empty world: closing holds nothing
    ctx, (shoe,) = context(shoe_in_scene(ShoeState.SIDE, VisibleSide.OUTSIDE))
    plan = plan_place_first(ctx, shoe)
    result = execute_plan(plan, arm, gripper)
    assert result.status is SkillStatus.POSTCONDITION_FAILURE
    assert "holds nothing" in result.message
    # The arm stopped at the grasp pose: it did not carry air to the box.
    assert ROBOT.tcp_pose(np.array(arm.read_state().q))[2, 3] < shoe.height


class _HoldSignalWorld(EmptyWorld):
    """Every close reports a hold; the flange feels ``weight_n`` while closed (0.0: the hold signal lies)."""

    def __init__(self, weight_n: float) -> None:
        super().__init__()
        self.weight_n = weight_n
        self.closed = False

    def on_gripper(self, closed: bool, q: np.ndarray) -> bool:
        self.closed = closed
        return closed

    def payload_n(self) -> float:
        return self.weight_n if self.closed else 0.0


def test_a_lift_that_feels_no_shoe_ends_the_plan_before_the_transfer(
        context: SceneContext, shoe_in_scene: Callable[..., ShoeInScene]) -> None:
    ctx, (shoe,) = context(shoe_in_scene(ShoeState.SIDE, VisibleSide.OUTSIDE))
    plan = plan_place_first(ctx, shoe)
    results = {}
    for weight in (0.0, 2.4):  # a hold signal on air; a 245 g shoe
        world = _HoldSignalWorld(weight)
        arm = SimArm(ROBOT, world, SimClock(math.inf))
        arm.connect()
        gripper = SimGripper(world, arm, settle_s=0.0)
        gripper.connect()
        results[weight] = execute_plan(plan, arm, gripper)
        if weight == 0.0:  # stopped right after the lift, above where it grasped: nothing went to the box
            lift_end = next(m for m in plan.steps if isinstance(m, ArmMotion) and m.purpose == "lift the shoe")
            np.testing.assert_allclose(arm.read_state().q, lift_end.segment.q[-1], atol=1e-6)
    assert results[0.0].status is SkillStatus.POSTCONDITION_FAILURE
    assert "feels 0.0 N of load" in results[0.0].message and "holds nothing" in results[0.0].message
    assert results[2.4].ok, results[2.4].message


def test_an_arm_that_moved_since_planning_is_refused_before_motion() -> None:
    arm, gripper = _devices()
    plan = _move_plan(HOME + 0.05, HOME + 0.2)
    result = execute_plan(plan, arm, gripper)
    assert (
        result.status is SkillStatus.EXECUTION_FAILURE
        and "away from where the motion starts" in result.message
    )
    assert np.allclose(arm.read_state().q, HOME)


def test_cancel_event_before_start() -> None:
    arm, gripper = _devices()
    cancel = threading.Event()
    cancel.set()
    assert execute_plan(_move_plan(HOME, HOME + 0.3), arm, gripper, cancel).status is SkillStatus.CANCELED


def test_polled_execution_and_cancel_stop_the_arm() -> None:
    arm, gripper = _devices(time_scale=1.0)  # real time so the motion is still running when cancelled
    target = HOME + np.array([1.5, 0.0, 0.0, 0.0, 0.0, 0.0])
    run = PlanExecution(_move_plan(HOME, target), arm, gripper)
    assert run.poll() is None
    run.start()
    deadline = time.monotonic() + 5.0
    while not arm.is_moving and time.monotonic() < deadline:
        time.sleep(0.005)
    assert run.poll() is None
    run.cancel()
    run.cancel()  # safe twice
    result = run.wait(timeout=5.0)
    assert result is not None and result.status is SkillStatus.CANCELED
    q = np.array(arm.read_state().q)
    assert not np.allclose(q, target, atol=1e-3)  # stopped short
    arm.close()


class _BrokenArm(Arm):
    """An arm whose execute always fails (device unavailable)."""

    def __init__(self) -> None:
        self._connected = True

    def connect(self) -> None: ...

    def close(self) -> None: ...

    @property
    def is_connected(self) -> bool:
        return True

    def read_state(self) -> JointState:
        return JointState(tuple(HOME))

    def execute(self, trajectory: JointTrajectory, timeout: float | None = None) -> JointState:
        from hal.interfaces import DeviceUnavailableError

        raise DeviceUnavailableError("no arm answers on shoepack/cell0/arm/execute")

    def stop(self) -> None: ...

    def reset(self) -> None: ...


def test_device_failure_is_an_execution_failure_value() -> None:
    _, gripper = _devices()
    result = execute_plan(_move_plan(HOME, HOME + 0.1), _BrokenArm(), gripper)
    assert result.status is SkillStatus.EXECUTION_FAILURE and "no arm answers" in result.message


class _LateMotionArm(SimArm):
    """A sim arm whose worker sends its motion only after the first stop: the race a cancel must survive.

    ``read_state`` (the executor reads it just before each execute, after its look at the cancel flag)
    blocks the worker until a stop has arrived while the arm was still idle.
    """

    def __init__(self) -> None:
        super().__init__(ROBOT, EmptyWorld(), SimClock(1.0))
        self.worker_waits = threading.Event()
        self.first_stop = threading.Event()

    def read_state(self) -> JointState:
        if threading.current_thread().name.startswith("skill-") and not self.first_stop.is_set():
            self.worker_waits.set()
            self.first_stop.wait(5.0)
        return super().read_state()

    def stop(self) -> None:
        self.first_stop.set()
        super().stop()


def test_cancel_halts_a_motion_sent_just_after_its_first_stop() -> None:
    arm = _LateMotionArm()
    arm.connect()
    gripper = SimGripper(EmptyWorld(), arm, settle_s=0.0)
    gripper.connect()
    long_move = _move_plan(HOME, HOME + np.array([1.5, 0.0, 0.0, 0.0, 0.0, 0.0]))  # several seconds
    run = PlanExecution(long_move, arm, gripper)
    run.start()
    assert arm.worker_waits.wait(5.0)  # the worker has passed its cancel check and is about to execute
    assert run.cancel() is True  # the first stop finds the arm idle; the motion that follows is stopped too
    result = run.poll()
    assert result is not None and result.status is SkillStatus.CANCELED
    assert arm.last_motion is not None and arm.last_motion.outcome == "stopped"
    assert not arm.is_moving and 0 < result.robot_time_s < long_move.steps[0].duration
    arm.close()
