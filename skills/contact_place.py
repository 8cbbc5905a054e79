"""Place a top-state shoe on the rim of a long wall so that contact and gravity turn it onto its side.

The shoe is carried with its X axis along the box, lowered until its sole is just above the rim, its
midline ``offset_m`` inside the wall (so its centre of mass overhangs the box), and released; it tips
inwards and lands on its side with its sole against that wall (paper: "Reorienting through contact";
about 10 mm offset, a per-shoe-type parameter).

``contact_place`` drops the second shoe over wall C (Z = +Y_box), the paper's method. The first shoe
gives only the direction (which way round): the heading is the box's X axis, which perception
measures from the whole rim to a fraction of a degree, where a shoe's keypoints in the box are off by
a few degrees, enough to drop the second shoe askew onto a wall.

``contact_place_first`` drops a top shoe over wall B (Z = -Y_box, where the first shoe lies) into the
empty box: the way on for a pair whose top shoes will not topple (the tree falls back to it after
failed top -> side topples). The face towards wall B turns up, so of the two headings along the box
it takes the one that leaves the side it is asked for visible; either pairs, since the second drop
over wall C leaves the opposite face up.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from domain.perceived import KEYPOINT_NAMES, PerceivedBox, PerceivedShoe
from domain.scene import ShoeState, VisibleSide
from skills.geometry import box_rim_z, rotate_z, validate_box, validate_shoe, yaw_between
from skills.params import ContactPlaceParams
from skills.pick import add_pick, grasp_clear_of_walls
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
    _check_top(shoe)
    fx = np.array([first_x_axis[0], first_x_axis[1], 0.0], dtype=float)
    if not np.all(np.isfinite(fx)) or np.linalg.norm(fx) < 1e-6:
        raise precondition(f"first_x_axis must be a finite non-vertical direction, got {first_x_axis!r}")
    x_box = np.asarray(box.x_axis, dtype=float)
    heading = -x_box if float(fx @ x_box) > 0.0 else x_box
    return _plan_drop(ctx, box, shoe, heading, None, _offset(params, offset_m, retry), params)


def plan_contact_place_first(
    ctx: SkillContext,
    shoe: PerceivedShoe,
    want_visible: VisibleSide,
    offset_m: float | None = None,
    params: ContactPlaceParams = DEFAULT_CONTACT_PLACE,
    retry: Retry | None = None,
) -> MotionPlan:
    """Pick a top-state shoe and drop it over the rim near P_B into the empty box, ``want_visible`` up."""
    validate_shoe(shoe)
    box = validate_box(ctx.perception.box)
    _check_top(shoe)
    if ctx.perception.shoes_in_box:
        raise precondition(f"contact_place_first needs an empty box, it holds {len(ctx.perception.shoes_in_box)}")
    outward = _outward(shoe)
    x_now = np.array([np.cos(shoe.yaw), np.sin(shoe.yaw), 0.0])
    x_box, y_box = np.asarray(box.x_axis, dtype=float), np.asarray(box.y_axis, dtype=float)
    for heading in (x_box, -x_box):
        towards_b = float(rotate_z(outward, yaw_between(x_now, heading)) @ y_box) > 0.0
        if (VisibleSide.OUTSIDE if towards_b else VisibleSide.INSIDE) is want_visible:
            break
    return _plan_drop(ctx, box, shoe, heading, want_visible, _offset(params, offset_m, retry), params)


def _check_top(shoe: PerceivedShoe) -> None:
    if shoe.state is not ShoeState.TOP:
        raise precondition(f"contact placement needs a top-state shoe, the shoe is {shoe.state}")


def _offset(params: ContactPlaceParams, offset_m: float | None, retry: Retry | None) -> float:
    offset = retried_offset(params.offset_m if offset_m is None else float(offset_m), retry)
    if not np.isfinite(offset) or not -0.05 <= offset <= 0.05:
        raise precondition(f"offset_m {offset} m is outside the sensible -0.05..0.05 m")
    return offset


def _outward(shoe: PerceivedShoe) -> NDArray[np.float64]:
    """Horizontal direction from the shoe's inside keypoint to its outside one: where its outside faces."""
    kp = np.asarray(shoe.keypoints, dtype=float)
    d = kp[KEYPOINT_NAMES.index("outside")] - kp[KEYPOINT_NAMES.index("inside")]
    d[2] = 0.0
    norm = float(np.linalg.norm(d))
    if not np.isfinite(norm) or norm < 1e-3:
        raise precondition("the shoe's inside and outside keypoints do not tell which face is which")
    return np.asarray(d / norm, dtype=float)


def _plan_drop(ctx: SkillContext, box: PerceivedBox, shoe: PerceivedShoe, heading: NDArray[np.float64],
               first_visible: VisibleSide | None, offset: float, params: ContactPlaceParams) -> MotionPlan:
    """Turn the shoe to ``heading`` and release it ``offset`` inside the rim: of wall B as the first shoe, to
    end with ``first_visible`` up, or of wall C as the second (``first_visible`` None)."""
    near_b = first_visible is not None
    x_now = np.array([np.cos(shoe.yaw), np.sin(shoe.yaw), 0.0])
    turn = yaw_between(x_now, heading)
    y_box = np.asarray(box.y_axis, dtype=float)
    target = (np.asarray(box.p_b, dtype=float) - offset * y_box if near_b
              else np.asarray(box.p_c, dtype=float) + offset * y_box)
    name = "contact_place_first" if near_b else "contact_place"
    builder = PlanBuilder(ctx, name, params.speed_scale)
    grasp = add_pick(builder, shoe, params, transfer_height(box, shoe, params), grasp_clear_of_walls(shoe, box, params))
    release_z = box_rim_z(box) + grasp.held_depth + params.rim_gap
    add_place(
        builder, grasp, turn, target, release_z, params, release_z + params.retreat_height, contact=True
    )
    x_after = rotate_z(x_now, turn)
    return builder.build(
        f"side state in the box near {'P_B' if near_b else 'P_C'} after tipping over the rim, Z axis "
        f"{'-' if near_b else '+'}Y_box, X axis {np.round(x_after, 3).tolist()}",
        ShoeState.SIDE,
        first_visible,
        {"x_after_x": float(x_after[0]), "x_after_y": float(x_after[1]), "offset_m": offset},
    )
