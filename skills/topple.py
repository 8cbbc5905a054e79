"""Toppling by gripper rotation (Algorithm 1): side -> top (eqs. 9, 10, 10s), top -> side (eqs. 11, 12, 12s).

The fingertip is put on the contact point with the gripper tilted by beta, then the gripper turns
by alpha about its base (the flange) while the fingertip follows the chord of the shoe's own
rotation by the toppling angle theta; the centre of mass passes over the toppling edge and gravity
finishes the topple. The section-plane arc comes from :func:`domain.toppling.gripper_arc`, the
calibration of unset parameters from :mod:`domain.motions` (:func:`side_defaults` is re-exported here).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from domain.motions import SLENDER_SIDE_DEFAULTS, TOP_DEFAULTS, side_defaults
from domain.perceived import PerceivedShoe
from domain.scene import ShoeState, VisibleSide
from domain.toppling import (
    GripperArc,
    ToppleAngles,
    ToppleGeometryError,
    gripper_arc,
    side_angles,
    top_angles,
)
from skills.cartesian import CONTACT_TCP_SPEED
from skills.geometry import UP, face_direction, horizontal_unit, side_state_z, validate_shoe
from skills.kinematics import tool_yaw, wrap_angle
from skills.params import TOP_TOPPLE, ToppleParams
from skills.plan import MotionPlan, PlanBuilder, SkillContext
from skills.results import planning, precondition
from skills.retry import Retry, retried_side_topple, retried_top_topple

__all__ = ["AUTO_SIDE_TOPPLE", "plan_topple_side", "plan_topple_top", "side_defaults"]

AUTO_SIDE_TOPPLE = ToppleParams()
"""topple_side's default: every calibration field unset, chosen by :func:`side_defaults` (``auto``)."""


def _tool_pose(
    tip: NDArray[np.float64], z_axis: NDArray[np.float64], x_axis: NDArray[np.float64]
) -> NDArray[np.float64]:
    z = z_axis / np.linalg.norm(z_axis)
    x = x_axis - (x_axis @ z) * z
    x /= np.linalg.norm(x)
    t = np.eye(4)
    t[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    t[:3, 3] = tip
    return t


def _execute_arc(
    builder: PlanBuilder,
    shoe: PerceivedShoe,
    pivot: NDArray[np.float64],
    d: NDArray[np.float64],
    arc: GripperArc,
    params: ToppleParams,
) -> None:
    """Append close, approach, contact, rotation, retreat for an arc in the plane (d, up) at ``pivot``."""
    table_z = builder.ctx.table_z

    def world(uv: NDArray[np.float64]) -> NDArray[np.float64]:
        point: NDArray[np.float64] = pivot + float(uv[0]) * d + (table_z + float(uv[1])) * UP
        return point

    def direction(phi: float) -> NDArray[np.float64]:
        return math.cos(phi) * d + math.sin(phi) * UP

    shoe_x = np.array([math.cos(shoe.yaw), math.sin(shoe.yaw), 0.0])
    here = tool_yaw(builder.tcp())
    x_axis = shoe_x if abs(wrap_angle(shoe.yaw - here)) <= math.pi / 2 else -shoe_x
    n = max(2, math.ceil((arc.phi_end - arc.phi_start) / params.arc_step) + 1)
    poses = [
        _tool_pose(world(arc.fingertip(phi)), direction(phi), x_axis)
        for phi in np.linspace(arc.phi_start, arc.phi_end, n)
    ]
    start = poses[0]
    pre = start.copy()
    pre[:3, 3] -= params.approach_distance * start[:3, 2]
    builder.gripper(True, "close the fingers into a compact tip")
    builder.joint_to(pre, "approach the contact point")
    builder.line_to(start, "move onto the contact point", contact=True)
    builder.path(poses, "rotate the gripper about its base", touches="the shoe", tcp_speed=CONTACT_TCP_SPEED)
    end = poses[-1].copy()
    end[2, 3] += params.retreat_height
    builder.line_to(end, "retreat upwards")


def _calibration(params: ToppleParams) -> tuple[float, float, float]:
    """(contact_inset, press_depth, overshoot) after ``with_defaults`` (domain.motions.ToppleMotion.calibration)."""
    return params.calibration()


def _angles_or_refuse(skill: str, compute: object, *args: float) -> ToppleAngles:
    try:
        angles: ToppleAngles = compute(*args)  # type: ignore[operator]
    except ToppleGeometryError as exc:
        raise planning(f"{skill}: {exc}") from exc
    if not angles.feasible:
        raise planning(
            f"{skill}: initial gripper tilt beta {math.degrees(angles.beta):.1f} deg exceeds beta_max "
            f"{math.degrees(angles.beta_max):.1f} deg: the fingertip would hit the table"
        )
    return angles


def plan_topple_side(
    ctx: SkillContext,
    shoe: PerceivedShoe,
    direction: NDArray[np.float64] | None = None,
    params: ToppleParams = AUTO_SIDE_TOPPLE,
    retry: Retry | None = None,
) -> MotionPlan:
    """Side -> top: tip the shoe about its sole edge so the sole lands on the table.

    ``direction`` (world, horizontal) is the way the shoe should tip; None = towards the sole, as
    Algorithm 1's toppleDirection finds it from the topline keypoint. A direction towards the upper
    is refused (that tips the shoe onto its upper). Unset calibration fields of ``params`` come from
    :func:`side_defaults` for ``params.side_rotation`` (``auto``: the slender rotation for a slender
    section); a ``retry`` changes them by skills.retry's rule; the plan's notes record the values used.
    Raises SkillPlanningError.
    """
    validate_shoe(shoe)
    if shoe.state is not ShoeState.SIDE:
        raise precondition(f"topple_side needs a side-state shoe, the shoe is {shoe.state}")
    calibration = side_defaults(shoe.width, shoe.height, params.side_rotation)
    params = retried_side_topple(params.with_defaults(calibration), retry, calibration is SLENDER_SIDE_DEFAULTS)
    z_h = side_state_z(shoe)
    d = -z_h
    if direction is not None:
        given = horizontal_unit(np.asarray(direction, dtype=float), "direction")
        if float(given @ d) < 0.7:
            raise precondition(
                "topple_side can only tip the shoe towards its sole (the given direction is not)"
            )
    length = params.gripper_length if params.gripper_length is not None else ctx.robot.tcp_offset
    w, h = shoe.height, shoe.width  # the paper's W (width, vertical now) and H (height, across now)
    angles = _angles_or_refuse("topple_side", side_angles, w, h, length)
    topline = shoe.keypoint("topline")
    pos = np.asarray(shoe.position, dtype=float)
    sole_offset = float((topline - pos) @ z_h) - h  # where the sole plane is, along z_h from the midpoint
    pivot = np.array([pos[0], pos[1], 0.0]) + sole_offset * z_h
    inset, press, overshoot = _calibration(params)
    arc = gripper_arc(np.array([-inset, w - press]), angles.theta * (1.0 + overshoot), length)
    builder = PlanBuilder(ctx, "topple_side", params.speed_scale)
    _execute_arc(builder, shoe, pivot, d, arc, params)
    return builder.build(
        "top state (sole on the table)",
        ShoeState.TOP,
        None,
        {"theta": angles.theta, "alpha": angles.alpha, "beta": angles.beta, "beta_max": angles.beta_max,
         "contact_inset": inset, "press_depth": press, "overshoot": overshoot},
    )


def plan_topple_top(
    ctx: SkillContext, shoe: PerceivedShoe, want_visible: VisibleSide, params: ToppleParams = TOP_TOPPLE,
    retry: Retry | None = None,
) -> MotionPlan:
    """Top -> side: tip the shoe sideways so that the ``want_visible`` face ends up looking up.

    It tips towards the other face (read off the inside/outside keypoints), which lands on the table.
    A ``retry`` changes the calibration by skills.retry's rule.
    """
    validate_shoe(shoe)
    params = retried_top_topple(params.with_defaults(TOP_DEFAULTS), retry)
    if shoe.state is not ShoeState.TOP:
        raise precondition(f"topple_top needs a top-state shoe, the shoe is {shoe.state}")
    want = VisibleSide(want_visible)
    d = face_direction(shoe, want.opposite())
    length = params.gripper_length if params.gripper_length is not None else ctx.robot.tcp_offset
    w, h = shoe.width, shoe.height
    angles = _angles_or_refuse("topple_top", top_angles, w, h, length)
    pos = np.asarray(shoe.position, dtype=float)
    pivot = np.array([pos[0], pos[1], 0.0]) + (w / 2.0) * d
    inset, press, overshoot = _calibration(params)
    arc = gripper_arc(np.array([-w / 2.0 - inset, h - press]), angles.theta * (1.0 + overshoot), length)
    builder = PlanBuilder(ctx, "topple_top", params.speed_scale)
    _execute_arc(builder, shoe, pivot, d, arc, params)
    return builder.build(
        f"side state with the {want} face up",
        ShoeState.SIDE,
        want,
        {"theta": angles.theta, "alpha": angles.alpha, "beta": angles.beta, "beta_max": angles.beta_max,
         "contact_inset": inset, "press_depth": press, "overshoot": overshoot},
    )
