"""Place a top-state second shoe on the rim of wall C so that contact and gravity turn it onto its side.

The shoe is carried with its X axis along the box, opposite the first shoe's, lowered until its sole is just above
the rim, its midline ``offset_m`` inside the wall (so its centre of mass overhangs the box), and
released; it tips inwards and lands on its side with Z = +Y_box (paper: "Reorienting through
contact"; about 10 mm offset, a per-shoe-type parameter).

The first shoe gives only the direction (which way round): the heading is the box's X axis, which
perception measures from the whole rim to a fraction of a degree, where a shoe's keypoints in the
box are off by a few degrees, enough to drop the second shoe askew onto a wall.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from domain.perceived import PerceivedShoe
from domain.scene import ShoeState
from skills.geometry import box_rim_z, rotate_z, validate_box, validate_shoe, yaw_between
from skills.params import ContactPlaceParams
from skills.pick import add_pick
from skills.place import add_place, transfer_height
from skills.plan import MotionPlan, PlanBuilder, SkillContext
from skills.results import precondition
from skills.retry import Retry, retried_offset

DEFAULT_CONTACT_PLACE = ContactPlaceParams()


def plan_contact_place(
    ctx: SkillContext,
    shoe: PerceivedShoe,
    first_x_axis: NDArray[np.float64],
    offset_m: float | None = None,
    params: ContactPlaceParams = DEFAULT_CONTACT_PLACE,
    retry: Retry | None = None,
) -> MotionPlan:
    """Pick a top-state shoe and drop it over the rim near P_C; ``offset_m`` overrides ``params.offset_m``,
    a ``retry`` moves it by skills.retry's rule."""
    validate_shoe(shoe)
    box = validate_box(ctx.perception.box)
    if shoe.state is not ShoeState.TOP:
        raise precondition(f"contact placement needs a top-state shoe, the shoe is {shoe.state}")
    offset = retried_offset(params.offset_m if offset_m is None else float(offset_m), retry)
    if not np.isfinite(offset) or not -0.05 <= offset <= 0.05:
        raise precondition(f"offset_m {offset} m is outside the sensible -0.05..0.05 m")
    fx = np.array([first_x_axis[0], first_x_axis[1], 0.0], dtype=float)
    if not np.all(np.isfinite(fx)) or np.linalg.norm(fx) < 1e-6:
        raise precondition(f"first_x_axis must be a finite non-vertical direction, got {first_x_axis!r}")
    x_now = np.array([np.cos(shoe.yaw), np.sin(shoe.yaw), 0.0])
    x_box = np.asarray(box.x_axis, dtype=float)
    turn = yaw_between(x_now, -x_box if float(fx @ x_box) > 0.0 else x_box)
    y_box = np.asarray(box.y_axis, dtype=float)
    target = np.asarray(box.p_c, dtype=float) + offset * y_box
    builder = PlanBuilder(ctx, "contact_place", params.speed_scale)
    grasp = add_pick(builder, shoe, params, transfer_height(box, shoe, params))
    release_z = box_rim_z(box) + grasp.held_depth + params.rim_gap
    add_place(
        builder, grasp, turn, target, release_z, params, release_z + params.retreat_height, contact=True
    )
    x_after = rotate_z(x_now, turn)
    return builder.build(
        f"side state in the box near P_C after tipping over the rim, Z axis +Y_box, X axis "
        f"{np.round(x_after, 3).tolist()}",
        ShoeState.SIDE,
        None,
        {"x_after_x": float(x_after[0]), "x_after_y": float(x_after[1]), "offset_m": offset},
    )
