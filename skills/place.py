"""place_first and place_second: pick a side-state shoe and place it into the box (the paper's placement rules).

First shoe: trisection point of P_B P_C closer to P_B, its Z axis (sole -> upper) along -Y_box.
Second shoe (side state): X axis opposite the first shoe's, trisection point closer to P_C, which
makes its Z axis +Y_box; a second shoe whose visible face would leave its X along the first's is
refused (the pair shows the same side: topple one first).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from domain.perceived import PerceivedBox, PerceivedShoe
from domain.scene import ShoeState
from skills.geometry import (
    box_floor_z,
    box_rim_z,
    rotate_z,
    side_state_z,
    trisection,
    validate_box,
    validate_shoe,
    yaw_between,
)
from skills.kinematics import tool_down_pose
from skills.params import PickPlaceParams
from skills.pick import Grasp, add_pick, grasp_clear_of_walls
from skills.plan import MotionPlan, PlanBuilder, SkillContext
from skills.results import precondition
from skills.retry import Retry, retried_placement

DEFAULT_PICK_PLACE = PickPlaceParams()


def transfer_height(box: PerceivedBox, shoe: PerceivedShoe, params: PickPlaceParams) -> float:
    """Lowest TCP height for carrying ``shoe`` over the box rim."""
    return box_rim_z(box) + shoe.height - params.grasp_depth + params.transfer_clearance


def add_place(
    builder: PlanBuilder,
    grasp: Grasp,
    turn: float,
    target: NDArray[np.float64],
    release_z: float,
    params: PickPlaceParams,
    retreat_z: float,
    *,
    contact: bool,
    where: str = "the box",
) -> None:
    """Carry the held shoe over ``target`` turned by ``turn`` (rad, about z), lower, open, rise
    (``where`` names the place in the steps' purposes). ``target`` is where the shoe's toe-heel midpoint
    goes: a shoe grasped off it (``grasp.offset``) is carried that far off, turned with it."""
    yaw = grasp.tool_yaw + turn
    c, s = np.cos(turn), np.sin(turn)
    dx, dy = grasp.offset
    xy = np.asarray(target, dtype=float)[:2] + np.array([c * dx - s * dy, s * dx + c * dy])
    builder.joint_to(
        tool_down_pose(np.array([xy[0], xy[1], grasp.lift_z]), yaw),
        f"carry over {where}",
        holding_depth=grasp.held_depth,
    )
    builder.line_to(
        tool_down_pose(np.array([xy[0], xy[1], release_z]), yaw),
        "lower into place",
        contact=contact,
        holding_depth=grasp.held_depth,
    )
    builder.gripper(False, "release the shoe")
    builder.line_to(tool_down_pose(np.array([xy[0], xy[1], retreat_z]), yaw), f"retreat from {where}")


def _side_shoe(ctx: SkillContext, shoe: PerceivedShoe) -> tuple[PerceivedBox, NDArray[np.float64]]:
    validate_shoe(shoe)
    box = validate_box(ctx.perception.box)
    if shoe.state is not ShoeState.SIDE:
        raise precondition(f"placing as a side-state shoe needs the side state, the shoe is {shoe.state}")
    return box, side_state_z(shoe)


def _plan_side_place(
    ctx: SkillContext,
    shoe: PerceivedShoe,
    skill: str,
    near_b: bool,
    z_target: NDArray[np.float64],
    params: PickPlaceParams,
    first_x: NDArray[np.float64] | None,
) -> MotionPlan:
    box, z_now = _side_shoe(ctx, shoe)
    turn = yaw_between(z_now, z_target)
    x_after = rotate_z(np.array([np.cos(shoe.yaw), np.sin(shoe.yaw), 0.0]), turn)
    if first_x is not None:
        fx = np.array([first_x[0], first_x[1], 0.0])
        if not np.all(np.isfinite(fx)) or np.linalg.norm(fx) < 1e-6:
            raise precondition(f"first_x_axis must be a finite non-vertical direction, got {first_x!r}")
        if float(x_after @ fx) / np.linalg.norm(fx) > -0.5:
            raise precondition(
                "with its sole towards wall C the second shoe's X axis would not oppose the "
                "first shoe's: the pair shows the same side (topple one shoe first)"
            )
    builder = PlanBuilder(ctx, skill, params.speed_scale)
    grasp = add_pick(builder, shoe, params, transfer_height(box, shoe, params), grasp_clear_of_walls(shoe, box, params))
    target = trisection(box, near_b)
    if params.sole_clearance is not None:
        # The sole lies sole_offset behind the toe-heel midpoint along -Z (Z = z_target after the turn).
        sole_offset = float((shoe.keypoint("topline") - shoe.position) @ z_now) - shoe.width
        wall = np.asarray(box.p_b if near_b else box.p_c, dtype=float)
        target = wall + z_target * (params.sole_clearance - sole_offset)
        target[2] = box_floor_z(box)
    release_z = box_floor_z(box) + grasp.held_depth + params.release_gap
    add_place(
        builder, grasp, turn, target, release_z, params, release_z + params.retreat_height, contact=False
    )
    where = "P_B" if near_b else "P_C"
    return builder.build(
        f"side state in the box at the trisection point near {where}, Z axis "
        f"{'-' if near_b else '+'}Y_box, X axis {np.round(x_after, 3).tolist()}",
        ShoeState.SIDE,
        shoe.visible_side,
        {"x_after_x": float(x_after[0]), "x_after_y": float(x_after[1])},
    )


def plan_place_first(
    ctx: SkillContext, shoe: PerceivedShoe, params: PickPlaceParams = DEFAULT_PICK_PLACE, retry: Retry | None = None
) -> MotionPlan:
    """Pick a side-state shoe and place it as the first shoe (near P_B, Z = -Y_box); a ``retry`` puts its sole
    against wall B (skills.retry).

    Raises SkillPlanningError. The plan's notes ``x_after_x``/``x_after_y`` give the X axis the shoe
    will have in the box (pass it as ``first_x_axis`` to the second shoe's planner).
    """
    box = validate_box(ctx.perception.box)
    return _plan_side_place(
        ctx, shoe, "place_first", True, -np.asarray(box.y_axis, dtype=float), retried_placement(params, retry), None
    )


def plan_place_second(
    ctx: SkillContext,
    shoe: PerceivedShoe,
    first_x_axis: NDArray[np.float64],
    params: PickPlaceParams = DEFAULT_PICK_PLACE,
    retry: Retry | None = None,
) -> MotionPlan:
    """Pick a side-state shoe and place it as the second shoe (near P_C, Z = +Y_box, X opposite the first); a
    ``retry`` puts its sole against wall C (skills.retry)."""
    box = validate_box(ctx.perception.box)
    return _plan_side_place(
        ctx,
        shoe,
        "place_second",
        False,
        np.asarray(box.y_axis, dtype=float),
        retried_placement(params, retry),
        np.asarray(first_x_axis, dtype=float),
    )


def first_shoe_x_axis(plan: MotionPlan) -> NDArray[np.float64]:
    """The X axis the first shoe will have in the box, from its plan."""
    return np.array([plan.notes["x_after_x"], plan.notes["x_after_y"], 0.0])

