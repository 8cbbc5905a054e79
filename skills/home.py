"""go_home: one jerk-limited joint move back to the robot's home configuration (between pairs, giving up).

No shoe is involved and nothing is perceived: the move starts where the arm is (``ctx.q_current``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hal.robot import HOME_Q
from skills.plan import ArmMotion, MotionPlan, SkillContext
from skills.trajectory import DEFAULT_SPEED_SCALE, joint_move_segment


@dataclass(frozen=True)
class HomeParams:
    """go_home: the fraction of the robot's speed and acceleration limits the move uses."""

    speed_scale: float = DEFAULT_SPEED_SCALE


DEFAULT_HOME = HomeParams()


def plan_go_home(ctx: SkillContext, params: HomeParams = DEFAULT_HOME) -> MotionPlan:
    """The joint move from ``ctx.q_current`` to HOME_Q; raises TrajectoryError for a configuration out of limits."""
    segment = joint_move_segment(np.asarray(ctx.q_current, dtype=float), np.array(HOME_Q), ctx.robot.limits,
                                 params.speed_scale)
    return MotionPlan("go_home", (ArmMotion(segment, "back to home"),), "arm at home", segment.duration)
