"""take_out and separate: lift a shoe and set it down on free table just as it was held.

take_out: a shoe that lies in the box in a way the pair cannot keep (on its sole or sole up, or
showing the same side as the other shoe) does not end the pair: taken out, it is a table shoe like
any other, which the packing planner reorients and places again. separate: a shoe that touches its
partner on the table (a topple or push rolled it there) is moved off it: touching, the two are one
blob to the camera, the fingers closing on one meet the other, and a topple rolls one into the
other.

The gripper neither turns nor rolls the shoe on the way, so it lands in the state it had, showing the
same side (the registry's outcome: state and side kept); where it lands is the free spot of the
table's work area with the most room around it, since the next step is usually a topple, which
needs room beside the shoe.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from domain.perceived import PerceivedBox, PerceivedShoe, Perception
from domain.scene import SHOE_AREA
from skills.checks import CheckConfig
from skills.geometry import validate_box, validate_shoe
from skills.params import PickPlaceParams
from skills.pick import add_pick, grasp_clear_of_walls
from skills.place import add_place, transfer_height
from skills.plan import MotionPlan, PlanBuilder, SkillContext
from skills.results import SkillPlanningError, planning, precondition
from skills.retry import Retry


@dataclass(frozen=True)
class TakeOutParams(PickPlaceParams):
    """Where on the table a shoe taken out of the box may be set down, and how much room it needs."""

    work_area: tuple[tuple[float, float], tuple[float, float]] = SHOE_AREA
    """(x_min, x_max), (y_min, y_max) of the set-down point: table the camera sees whole and the arm reaches."""
    clearance: float = 0.04
    """Least gap between the set-down shoe's footprint and any other shoe's or the box's."""
    grid: int = 7
    """Candidate spots per side of the work area."""
    ample_room: float = 0.10
    """separate: of the spots that leave at least this much room, the nearest to where the shoe lies (a short
    move that leaves it mid-view; a retry takes the spot with the most room)."""
    tries: int = 6
    """Spots tried, best first, before the skill reports no reachable one."""

    def __post_init__(self) -> None:
        super().__post_init__()
        (x0, x1), (y0, y1) = self.work_area
        if not (np.isfinite([x0, x1, y0, y1]).all() and x0 < x1 and y0 < y1):
            raise ValueError(f"work_area must be two increasing finite ranges, got {self.work_area}")
        for name in ("clearance", "ample_room"):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"{name} must be a non-negative length, got {getattr(self, name)}")
        if self.grid < 2 or self.tries < 1:
            raise ValueError(f"grid must be at least 2 and tries at least 1, got {self.grid} and {self.tries}")


DEFAULT_TAKE_OUT = TakeOutParams()

Rectangle = NDArray[np.float64]
"""An oriented rectangle on the table as its 4 corners (4 x 2)."""


def rectangle(centre: NDArray[np.float64], yaw: float, length: float, width: float) -> Rectangle:
    """The corners of a ``length`` x ``width`` rectangle centred at ``centre`` (xy), its length along ``yaw``."""
    along = np.array([np.cos(yaw), np.sin(yaw)]) * length / 2
    across = np.array([-np.sin(yaw), np.cos(yaw)]) * width / 2
    c = np.asarray(centre, dtype=float)[:2]
    return np.array([c + along + across, c - along + across, c - along - across, c + along - across])


def gap(a: Rectangle, b: Rectangle) -> float:
    """A lower bound of the distance between two convex polygons: their widest separation along an edge
    normal (separating axes), negative when they overlap."""
    widest = -np.inf
    for poly in (a, b):
        for p, q in zip(poly, np.roll(poly, -1, axis=0), strict=True):
            edge = q - p
            normal = np.array([-edge[1], edge[0]]) / max(float(np.linalg.norm(edge)), 1e-12)
            pa, pb = a @ normal, b @ normal
            widest = max(widest, float(max(pb.min() - pa.max(), pa.min() - pb.max())))
    return widest


def footprint(shoe: PerceivedShoe, at: NDArray[np.float64] | None = None) -> Rectangle:
    """The shoe's footprint on the table (length by width, along its heading), where it is or at ``at``."""
    return rectangle(shoe.position if at is None else at, shoe.yaw, shoe.length, shoe.width)


def box_footprint(box: PerceivedBox, wall: float = CheckConfig.wall_thickness) -> Rectangle:
    """The box's outer footprint: its inner size (what perception measures) plus a wall each side."""
    x = np.asarray(box.x_axis, dtype=float)
    return rectangle(np.asarray(box.center, dtype=float), float(np.arctan2(x[1], x[0])),
                     box.size[0] + 2 * wall, box.size[1] + 2 * wall)


def set_down_spots(perception: Perception, shoe: PerceivedShoe, box: PerceivedBox,
                   params: TakeOutParams = DEFAULT_TAKE_OUT, near: bool = False) -> list[NDArray[np.float64]]:
    """Free spots for ``shoe`` on the table (xy), the most room around them first; ``near``: those with
    ``ample_room`` nearest to where the shoe lies first (a short move that leaves it mid-view), then the rest.

    A spot is free when the shoe's footprint there, with its present heading, keeps ``clearance`` from
    every other perceived shoe (on the table or in the box) and from the box.
    """
    others = [footprint(s) for s in (*perception.shoes, *perception.shoes_in_box) if s is not shoe]
    others.append(box_footprint(box))
    (x0, x1), (y0, y1) = params.work_area
    scored: list[tuple[float, NDArray[np.float64]]] = []
    for x, y in itertools.product(np.linspace(x0, x1, params.grid), np.linspace(y0, y1, params.grid)):
        spot = np.array([x, y])
        room = min(gap(footprint(shoe, spot), other) for other in others)
        if room >= params.clearance:
            scored.append((room, spot))
    here = np.asarray(shoe.position, dtype=float)[:2]

    def order(entry: tuple[float, NDArray[np.float64]]) -> tuple[bool, float]:
        room, spot = entry
        if near and room >= params.ample_room:
            return False, float(np.linalg.norm(spot - here))
        return True, -room

    scored.sort(key=order)
    return [spot for _, spot in scored]


def plan_take_out(ctx: SkillContext, shoe: PerceivedShoe, params: TakeOutParams = DEFAULT_TAKE_OUT) -> MotionPlan:
    """Pick ``shoe`` from the box (or off its rim) and set it down on the table at the best free spot.

    Raises SkillPlanningError: a planning failure when no spot is free, or none of the best
    ``params.tries`` can be reached with a checked plan (the first refusal is named).
    """
    return _plan_set_down(ctx, shoe, params, "take_out", from_box=True)


def plan_separate(ctx: SkillContext, shoe: PerceivedShoe, params: TakeOutParams = DEFAULT_TAKE_OUT,
                  retry: Retry | None = None) -> MotionPlan:
    """Pick a table ``shoe`` off the shoe it touches (or out of its roll's way) and set it down, as it lay, on the
    nearest spot with ``ample_room``; a ``retry`` (it left them crowded) on the spot with the most room.

    Raises SkillPlanningError: a precondition failure for a shoe in the box, otherwise as :func:`plan_take_out`.
    """
    if any(s is shoe for s in ctx.perception.shoes_in_box):
        raise precondition("separate moves a shoe on the table; this one is in the box (take_out lifts it out)")
    return _plan_set_down(ctx, shoe, params, "separate", from_box=False, near=retry is None)


def _plan_set_down(ctx: SkillContext, shoe: PerceivedShoe, params: TakeOutParams, skill: str,
                   from_box: bool, near: bool = False) -> MotionPlan:
    validate_shoe(shoe)
    box = validate_box(ctx.perception.box)
    spots = set_down_spots(ctx.perception, shoe, box, params, near=near)
    if not spots:
        raise planning(f"{skill}: no spot of the work area {params.work_area} leaves "
                       f"{params.clearance * 1e3:.0f} mm around the shoe")
    refusals: list[str] = []
    for spot in spots[:params.tries]:
        try:
            return _plan_to(ctx, shoe, box, spot, params, skill, from_box)
        except SkillPlanningError as exc:
            refusals.append(str(exc))
    raise planning(f"{skill}: none of the {len(refusals)} best free spots can be reached; the first: {refusals[0]}")


def _plan_to(ctx: SkillContext, shoe: PerceivedShoe, box: PerceivedBox, spot: NDArray[np.float64],
             params: TakeOutParams, skill: str, from_box: bool) -> MotionPlan:
    builder = PlanBuilder(ctx, skill, params.speed_scale)
    grasp = add_pick(builder, shoe, params, transfer_height(box, shoe, params), grasp_clear_of_walls(shoe, box, params))
    release_z = ctx.table_z + grasp.held_depth + params.release_gap
    add_place(builder, grasp, 0.0, np.array([spot[0], spot[1], ctx.table_z]), release_z, params,
              release_z + params.retreat_height, contact=False, where="the table")
    return builder.build(
        f"on the table at ({spot[0]:.3f}, {spot[1]:.3f}) in the state it had",
        shoe.state,
        shoe.visible_side,
        {"spot_x": float(spot[0]), "spot_y": float(spot[1])},
    )
