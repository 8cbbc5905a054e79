"""What a planner returns and what it plans from: MotionPlan, its steps, SkillContext, PlanBuilder.

A :class:`MotionPlan` is a sequence of timed arm motions and gripper actions plus the state the
skill expects to produce. It is data: nothing moves until :mod:`skills.executor` runs it, and every
plan has passed :func:`skills.checks.check_plan` before a planner returns it.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import NDArray

from domain.perceived import Perception
from domain.scene import ShoeState, VisibleSide
from hal.messages import JointTrajectory
from hal.robot import RobotDescription
from skills.cartesian import PathError, linear_segment, pose_path_segment
from skills.ik import IkSolver, UnreachableError
from skills.kinematics import wrap_angle
from skills.results import planning
from skills.trajectory import DEFAULT_SPEED_SCALE, Segment, TrajectoryError, joint_move_segment

GRIPPER_SETTLE_S = 0.5
"""Robot time a gripper action is budgeted (the soft fingers inflate or vent)."""


@dataclass(frozen=True)
class ArmMotion:
    """One timed arm motion; ``contact`` marks motions meant to touch something (shoe, box edge).

    ``holding_depth`` is how far below the TCP a held shoe reaches (0 when nothing is held); the
    checks keep that point above the table and out of the box walls too. ``touches`` names what the
    motion must be felt pushing (a push across the shoe, a topple's rotation): the executor checks the
    flange felt a force during it, and a plan that touched nothing reports so instead of success.
    ``weighs``: after this motion (a lift) the flange must feel at least this much more weight (N)
    than before the grasp: the held shoe's; the executor checks it where the arm reports its wrench.
    """

    segment: Segment
    purpose: str
    contact: bool = False
    holding_depth: float = 0.0
    touches: str = ""
    weighs: float = 0.0

    @cached_property
    def trajectory(self) -> JointTrajectory:
        """The message for hal's Arm (built on first use)."""
        return self.segment.to_trajectory()

    @property
    def duration(self) -> float:
        return self.segment.duration


@dataclass(frozen=True)
class GripperAction:
    """Close or open the gripper; ``expect_holding`` (unless None) is checked against the gripper's report."""

    close: bool
    purpose: str
    pressure: float = 1.0
    expect_holding: bool | None = None

    @property
    def duration(self) -> float:
        return GRIPPER_SETTLE_S


Step = ArmMotion | GripperAction


@dataclass(frozen=True)
class MotionPlan:
    """A checked plan: steps in order, what the skill expects to produce, and the robot time it takes."""

    skill: str
    steps: tuple[Step, ...]
    expected: str
    robot_time_s: float
    expected_state: ShoeState | None = None
    expected_visible: VisibleSide | None = None
    notes: dict[str, float] = field(default_factory=dict)

    @property
    def motions(self) -> tuple[ArmMotion, ...]:
        return tuple(s for s in self.steps if isinstance(s, ArmMotion))

    @property
    def q_start(self) -> NDArray[np.float64]:
        return self.motions[0].segment.q[0] if self.motions else np.full(6, np.nan)

    def to_json(self) -> dict[str, Any]:
        """The plan as a recording and an HMI show it: the skill, what it expects, and each step in order."""
        steps: list[dict[str, Any]] = []
        for step in self.steps:
            if isinstance(step, ArmMotion):
                steps.append({"kind": "arm", "purpose": step.purpose, "contact": step.contact, "touches": step.touches,
                              "duration_s": round(float(step.duration), 4),
                              "q_start": [round(float(v), 6) for v in step.segment.q[0]],
                              "q_end": [round(float(v), 6) for v in step.segment.q[-1]]})
            else:
                steps.append({"kind": "gripper", "purpose": step.purpose, "close": step.close,
                              "pressure": step.pressure})
        return {"skill": self.skill, "expected": self.expected, "robot_time_s": round(float(self.robot_time_s), 4),
                "expected_state": None if self.expected_state is None else str(self.expected_state),
                "expected_visible": None if self.expected_visible is None else str(self.expected_visible),
                "notes": {k: float(v) if math.isfinite(v) else None for k, v in self.notes.items()}, "steps": steps}

    @property
    def q_final(self) -> NDArray[np.float64]:
        return self.motions[-1].segment.q[-1] if self.motions else np.full(6, np.nan)


_SOLVERS: dict[tuple[int, int], IkSolver] = {}


def solver_for(robot: RobotDescription) -> IkSolver:
    """One IK solver per robot description and thread (a solver owns a pinocchio Data)."""
    import threading

    key = (id(robot), threading.get_ident())
    solver = _SOLVERS.get(key)
    if solver is None or solver.robot is not robot:
        solver = _SOLVERS[key] = IkSolver(robot)
    return solver


@dataclass(frozen=True)
class SkillContext:
    """What every planner plans from: the perceived world, the arm's configuration now, the robot."""

    perception: Perception
    q_current: NDArray[np.float64]
    robot: RobotDescription
    table_z: float = 0.0

    @property
    def ik(self) -> IkSolver:
        return solver_for(self.robot)


class PlanBuilder:
    """Accumulates steps from the current configuration; IK/path failures become planning errors."""

    def __init__(self, ctx: SkillContext, skill: str, speed_scale: float = DEFAULT_SPEED_SCALE) -> None:
        q = np.asarray(ctx.q_current, dtype=float)
        if q.shape != (6,) or not np.all(np.isfinite(q)):
            raise planning(f"{skill}: q_current must be 6 finite joint angles, got {ctx.q_current!r:.80}")
        self.ctx = ctx
        self.skill = skill
        self.speed_scale = speed_scale
        self.q = q
        self.steps: list[Step] = []
        self.ik = ctx.ik

    def tcp(self) -> NDArray[np.float64]:
        return self.ik.tcp_pose(self.q)

    def _push(self, segment: Segment, purpose: str, contact: bool, holding_depth: float, touches: str = "",
              weighs: float = 0.0) -> None:
        self.steps.append(ArmMotion(segment, purpose, contact, holding_depth, touches, weighs))
        self.q = segment.q[-1]

    def solve(self, pose: NDArray[np.float64], what: str) -> NDArray[np.float64]:
        here = self.tcp()
        guess = self.q.copy()  # turn the base by the change of azimuth: most of a transfer's motion
        guess[0] += wrap_angle(float(np.arctan2(pose[1, 3], pose[0, 3]) - np.arctan2(here[1, 3], here[0, 3])))
        try:
            return self.ik.solve_near(pose, self.q, max_joint_jump=2.0, guess=guess)
        except UnreachableError as exc:
            raise planning(f"{self.skill}: {what}: {exc}") from exc

    def joint_to(self, pose: NDArray[np.float64], purpose: str, holding_depth: float = 0.0) -> None:
        """Joint-space move to the IK solution closest to the current configuration."""
        q1 = self.solve(pose, purpose)
        try:
            seg = joint_move_segment(self.q, q1, self.ctx.robot.limits, self.speed_scale)
        except (TrajectoryError, ValueError) as exc:
            raise planning(f"{self.skill}: {purpose}: {exc}") from exc
        self._push(seg, purpose, False, holding_depth)

    def line_to(
        self,
        pose: NDArray[np.float64],
        purpose: str,
        *,
        contact: bool = False,
        holding_depth: float = 0.0,
        tcp_speed: float | None = None,
        touches: str = "",
        weighs: float = 0.0,
    ) -> None:
        """Straight-line TCP move (``touches``: what it must be felt pushing; ``weighs``: the least weight it
        must lift; see ArmMotion)."""
        self._cartesian(linear_segment, pose, purpose, contact or bool(touches), holding_depth, tcp_speed, touches,
                        weighs)

    def path(
        self,
        poses: Sequence[NDArray[np.float64]],
        purpose: str,
        *,
        contact: bool = False,
        holding_depth: float = 0.0,
        tcp_speed: float | None = None,
        touches: str = "",
    ) -> None:
        """TCP path through dense ``poses`` (the first is where the TCP is now)."""
        self._cartesian(pose_path_segment, poses, purpose, contact or bool(touches), holding_depth, tcp_speed, touches)

    def _cartesian(self, make: Callable[..., Segment], target: Any, purpose: str, contact: bool, holding_depth: float,
                   tcp_speed: float | None, touches: str = "", weighs: float = 0.0) -> None:
        """Plan a Cartesian segment with ``make`` (line or path) from here; a failure names the step."""
        kwargs = {} if tcp_speed is None else {"tcp_speed": tcp_speed}
        try:
            seg = make(self.ctx.robot, self.q, target, ik=self.ik, speed_scale=self.speed_scale, **kwargs)
        except (PathError, UnreachableError, TrajectoryError) as exc:
            raise planning(f"{self.skill}: {purpose}: {exc}") from exc
        self._push(seg, purpose, contact, holding_depth, touches, weighs)

    def gripper(self, close: bool, purpose: str, expect_holding: bool | None = None) -> None:
        self.steps.append(GripperAction(close, purpose, expect_holding=expect_holding))

    def build(
        self,
        expected: str,
        expected_state: ShoeState | None = None,
        expected_visible: VisibleSide | None = None,
        notes: dict[str, float] | None = None,
    ) -> MotionPlan:
        """The finished plan, checked; a plan that fails a check is refused with the reasons."""
        from skills.checks import check_plan

        robot_time = float(sum(s.duration for s in self.steps))
        plan = MotionPlan(
            self.skill,
            tuple(self.steps),
            expected,
            robot_time,
            expected_state,
            expected_visible,
            dict(notes or {}),
        )
        problems = check_plan(
            plan,
            self.ctx.robot,
            table_z=self.ctx.table_z,
            box=self.ctx.perception.box,
            q_start=np.asarray(self.ctx.q_current, dtype=float),
        )
        if problems:
            raise planning(f"{self.skill}: plan refused by the checks: " + "; ".join(problems[:5]))
        return plan
