"""Push a bottom-state (sole up) shoe over onto its side (Algorithm 1, Push).

Sole up, the centre of mass sits above the toppling edge, so a sideways push at the upper part
tips it. Pushing from the ``want_visible`` face towards the other one lays the other face on the
table and leaves ``want_visible`` looking up (paper: keypoint inside -> push from outside to inside
for the other shoe, and the converse).
"""

from __future__ import annotations

import math

import numpy as np

from domain.perceived import PerceivedShoe
from domain.scene import ShoeState, VisibleSide
from skills.cartesian import CONTACT_TCP_SPEED
from skills.geometry import face_direction, validate_shoe
from skills.kinematics import tool_down_pose, tool_yaw, wrap_angle
from skills.params import PushParams
from skills.plan import MotionPlan, PlanBuilder, SkillContext
from skills.results import precondition
from skills.retry import Retry, retried_push

DEFAULT_PUSH = PushParams()


def plan_push(
    ctx: SkillContext, shoe: PerceivedShoe, want_visible: VisibleSide, params: PushParams = DEFAULT_PUSH,
    retry: Retry | None = None,
) -> MotionPlan:
    """Bottom -> side with ``want_visible`` up (a ``retry`` changes the sweep by skills.retry's rule).
    Raises SkillPlanningError."""
    validate_shoe(shoe)
    params = retried_push(params, retry)
    if shoe.state is not ShoeState.BOTTOM:
        raise precondition(f"push needs a bottom-state shoe, the shoe is {shoe.state}")
    want = VisibleSide(want_visible)
    d = face_direction(shoe, want.opposite())
    pos = np.asarray(shoe.position, dtype=float)
    z = ctx.table_z + params.push_height(shoe.height)
    start_xy = pos[:2] - d[:2] * (shoe.width / 2.0 + params.clearance)
    end_xy = pos[:2] + d[:2] * params.push_past_midline
    builder = PlanBuilder(ctx, "push", params.speed_scale)
    here = tool_yaw(builder.tcp())
    yaw = shoe.yaw if abs(wrap_angle(shoe.yaw - here)) <= math.pi / 2 else shoe.yaw + math.pi
    yaw = here + wrap_angle(yaw - here)
    start = tool_down_pose(np.array([start_xy[0], start_xy[1], z]), yaw)
    above = start.copy()
    above[2, 3] += params.approach_height
    end = tool_down_pose(np.array([end_xy[0], end_xy[1], z]), yaw)
    up = end.copy()
    up[2, 3] += params.retreat_height
    builder.gripper(True, "close the fingers into a compact tip")
    builder.joint_to(above, "approach beside the shoe")
    builder.line_to(start, "descend beside the shoe")
    builder.line_to(end, "push across the shoe", touches="the shoe's side", tcp_speed=CONTACT_TCP_SPEED)
    builder.line_to(up, "retreat upwards")
    return builder.build(f"side state with the {want} face up", ShoeState.SIDE, want,
                         {"push_past_midline": params.push_past_midline})
