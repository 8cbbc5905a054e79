"""The plan checks catch what must never run: below the table, through a wall, over the limits, NaN."""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from domain.scene import ShoeState, VisibleSide
from hal.robot import HOME_Q, default_robot
from perception.oracle import perceive_box
from skills.cartesian import linear_segment
from skills.checks import check_plan
from skills.ik import IkSolver
from skills.kinematics import tool_down_pose
from skills.place import plan_place_first
from skills.plan import ArmMotion, MotionPlan
from skills.trajectory import Segment, joint_move_segment

if TYPE_CHECKING:
    from collections.abc import Callable

    from domain.perceived import PerceivedShoe
    from domain.scene import BoxPlacement, ShoeInScene
    from skills.plan import SkillContext

    SceneContext = Callable[..., tuple[SkillContext, tuple[PerceivedShoe, ...]]]

ROBOT = default_robot()
IK = IkSolver(ROBOT)
HOME = np.array(HOME_Q)


def _plan(*motions: ArmMotion) -> MotionPlan:
    return MotionPlan("test", motions, "nothing", sum(m.duration for m in motions))


def _line(q0: np.ndarray, xyz: tuple[float, float, float], contact: bool = False) -> ArmMotion:
    seg = linear_segment(ROBOT, q0, tool_down_pose(np.array(xyz), -np.pi / 2), ik=IK)
    return ArmMotion(seg, "line", contact)


def test_a_good_plan_passes(context: SceneContext, shoe_in_scene: Callable[..., ShoeInScene]) -> None:
    ctx, (shoe,) = context(shoe_in_scene(ShoeState.SIDE, VisibleSide.OUTSIDE))
    plan = plan_place_first(ctx, shoe)
    assert check_plan(plan, ROBOT, box=ctx.perception.box, q_start=ctx.q_current) == []


def test_pose_below_the_table_is_caught() -> None:
    above = IK.solve(tool_down_pose(np.array([0.5, 0.0, 0.05]), -np.pi / 2), HOME)
    m = _line(above, (0.5, 0.0, -0.02))
    problems = check_plan(_plan(m), ROBOT, table_z=0.0)
    assert any("below the table" in p for p in problems)
    # The same line over a table 10 cm lower is fine.
    assert not any("below the table" in p for p in check_plan(_plan(m), ROBOT, table_z=-0.1))


def test_passing_through_a_box_wall_is_caught_unless_contact_is_intended(scene_box: BoxPlacement) -> None:
    box = perceive_box(scene_box)
    y_wall = float(box.p_c[1])
    start = IK.solve(tool_down_pose(np.array([0.55, y_wall - 0.10, 0.06]), -np.pi / 2), HOME)
    sweep = _line(start, (0.55, y_wall + 0.08, 0.06))
    assert any("box wall" in p for p in check_plan(_plan(sweep), ROBOT, box=box))
    assert not any("box wall" in p for p in check_plan(_plan(replace(sweep, contact=True)), ROBOT, box=box))
    # Gripper 5 cm above the rim of wall C, but the held shoe reaches 12 cm below the TCP, into the wall.
    over = IK.solve(tool_down_pose(np.array([0.55, y_wall - 0.002, 0.20]), -np.pi / 2), HOME)
    held = replace(_line(over, (0.55, y_wall - 0.002, 0.16)), holding_depth=0.12)
    problems = check_plan(_plan(held), ROBOT, box=box)
    assert problems and all("held shoe passes through a box wall" in p for p in problems)


def test_limits_and_numbers() -> None:
    q1 = HOME + 0.5
    seg = joint_move_segment(HOME, q1)
    fast = Segment(seg.t / 3.0, seg.q, seg.qd * 3.0)
    problems = check_plan(_plan(ArmMotion(fast, "too fast")), ROBOT)
    assert any("velocity limit" in p for p in problems)
    nan_q = seg.q.copy()
    nan_q[5, 2] = np.nan
    assert any("NaN" in p for p in check_plan(_plan(ArmMotion(Segment(seg.t, nan_q, seg.qd), "nan")), ROBOT))
    wild = seg.q.copy()
    wild[:, 2] = 4.0
    assert any(
        "position limits" in p for p in check_plan(_plan(ArmMotion(Segment(seg.t, wild, seg.qd), "x")), ROBOT)
    )
    gap = Segment(seg.t * 2.5, seg.q, seg.qd / 2.5)
    assert any("sample gap" in p for p in check_plan(_plan(ArmMotion(gap, "slow samples")), ROBOT))


def test_discontinuity_and_start_mismatch() -> None:
    a = joint_move_segment(HOME, HOME + 0.2)
    b = joint_move_segment(HOME + 0.3, HOME + 0.4)
    problems = check_plan(_plan(ArmMotion(a, "a"), ArmMotion(b, "b")), ROBOT, q_start=HOME)
    assert any("step 1 (b): starts" in p for p in problems)
    problems = check_plan(_plan(ArmMotion(a, "a")), ROBOT, q_start=HOME + 0.1)
    assert any("step 0 (a): starts" in p for p in problems)


def test_workspace_bounds() -> None:
    near_base = IK.solve(tool_down_pose(np.array([0.3, 0.0, 0.3]), -np.pi / 2), HOME)
    m = _line(near_base, (0.15, -0.05, 0.3))  # 0.158 m from the base axis, inside reach_min 0.18
    assert any("workspace" in p for p in check_plan(_plan(m), ROBOT))
