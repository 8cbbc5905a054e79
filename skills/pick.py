"""Pick a shoe from above: grasp at the toe-heel midpoint with the yaw of eq. 5, descend, close, lift."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from domain.perceived import PerceivedBox, PerceivedShoe
from skills.checks import DEFAULT_CHECKS, CheckConfig
from skills.geometry import eq5_grasp_angle, validate_shoe
from skills.kinematics import tool_down_pose, tool_yaw, wrap_angle
from skills.params import PickPlaceParams
from skills.plan import GripperAction, PlanBuilder


@dataclass(frozen=True)
class Grasp:
    """How the shoe hangs: tool yaw at the grasp, shoe yaw, depth of the shoe below the TCP, lift height, and
    where the TCP holds it from its toe-heel midpoint (xy, m; zero unless grasped off it)."""

    tool_yaw: float
    shoe_yaw: float
    held_depth: float
    lift_z: float
    offset: tuple[float, float] = (0.0, 0.0)


def grasp_clear_of_walls(shoe: PerceivedShoe, box: PerceivedBox | None, params: PickPlaceParams,
                         checks: CheckConfig = DEFAULT_CHECKS) -> NDArray[np.float64]:
    """Where to grasp a shoe (xy): its toe-heel midpoint, moved up to ``params.max_grasp_shift`` away from a box
    wall whose face (inner for a shoe in the box, outer for one beside it) is closer than the gripper's radius
    and margin, so that the lift passes the plan checks: a shoe dropped by contact lies with its sole against
    wall C, one the drop threw back lies against the box's outside."""
    xy = np.asarray(shoe.position, dtype=float)[:2].copy()
    if box is None:
        return xy
    centre = np.asarray(box.center, dtype=float)[:2]
    need = checks.gripper_radius + checks.wall_margin + 0.002
    axes = (np.asarray(box.x_axis, dtype=float)[:2], np.asarray(box.y_axis, dtype=float)[:2])
    halves = (box.size[0] / 2, box.size[1] / 2)
    for k, (axis, half) in enumerate(zip(axes, halves, strict=True)):
        along = float((xy - centre) @ axis)
        across = abs(float((xy - centre) @ axes[1 - k])) - halves[1 - k] - checks.wall_thickness
        if across > need:  # beyond the ends of these walls
            continue
        inner, outer = half - abs(along), abs(along) - half - checks.wall_thickness
        if 0.0 <= inner < need:  # inside, near the wall's inner face: towards the middle
            xy -= np.sign(along) * axis * min(need - inner, params.max_grasp_shift)
        elif 0.0 <= outer < need:  # outside, near its outer face: away from the box
            xy += np.sign(along) * axis * min(need - outer, params.max_grasp_shift)
    return xy


def add_pick(builder: PlanBuilder, shoe: PerceivedShoe, params: PickPlaceParams, transfer_z: float,
             at: NDArray[np.float64] | None = None) -> Grasp:
    """Append open, approach, descend, close (expecting a hold) and lift to ``transfer_z`` or higher.

    The grasp closes at ``params.grip_pressure`` of the supply (the shoe type's, from its tree file).

    ``transfer_z`` is the lowest TCP height the following transfer needs (held shoe clear of the rim).
    ``at``: where to grasp (xy; default the toe-heel midpoint), e.g. a little off it, away from a wall.
    """
    validate_shoe(shoe)
    shoe_yaw = eq5_grasp_angle(shoe.keypoint("heel"), shoe.keypoint("toe"))
    here = tool_yaw(builder.tcp())
    # The gripper is symmetric under a half turn: take the grasp yaw nearer the present wrist.
    tool = min((shoe_yaw, shoe_yaw + math.pi), key=lambda y: abs(wrap_angle(y - here)))
    tool = here + wrap_angle(tool - here)
    table_z = builder.ctx.table_z
    grasp_z = table_z + shoe.height - params.grasp_depth
    xy = np.asarray(shoe.position if at is None else at, dtype=float)[:2]
    held = shoe.height - params.grasp_depth
    above = tool_down_pose(np.array([xy[0], xy[1], grasp_z + params.approach_height]), tool)
    grasp = tool_down_pose(np.array([xy[0], xy[1], grasp_z]), tool)
    lift_z = max(grasp_z + params.approach_height, transfer_z)
    builder.gripper(False, "open before the approach")
    builder.joint_to(above, "approach above the grasp")
    builder.line_to(grasp, "descend onto the shoe", contact=True)
    # PlanBuilder.gripper has no pressure argument: the grasp is the one close that takes the shoe type's.
    builder.steps.append(GripperAction(True, "grasp the shoe", pressure=params.grip_pressure, expect_holding=True))
    builder.line_to(
        tool_down_pose(np.array([xy[0], xy[1], lift_z]), tool), "lift the shoe", holding_depth=held,
        weighs=params.least_weight_n,
    )
    offset = xy - np.asarray(shoe.position, dtype=float)[:2]
    return Grasp(tool, shoe_yaw, held, lift_z, (float(offset[0]), float(offset[1])))
