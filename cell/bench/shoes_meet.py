"""A push that rolls one shoe into its partner, on the simulated station: what `cell sim shove` shows.

The pushed shoe lies sole up with its partner beside it, ``gap`` from its footprint; the real push
planner rolls it onto its side towards the partner, the simulated arm executes the plan, and the
section physics and the plan-view contact (hal.sim.plan_contact) decide where both end. The before
and after footprints are what the picture draws.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from cell.bench.skill_cell import sim_cell
from domain.catalogue import load_shoe
from domain.perceived import PerceivedShoe
from domain.scene import ShoeState, VisibleSide
from hal.sim.world import CellWorld
from skills.plan import MotionPlan, SkillContext
from skills.push import plan_push
from skills.take_out import gap

PUSHED_AT = (0.48, -0.15)
"""Footprint centre of the sole-up shoe (table the arm reaches and the camera sees)."""


@dataclass(frozen=True)
class Meeting:
    """One push into the partner: footprints before and after (world xy corners), the world's contact events."""

    shoe_type: str
    names: tuple[str, str]
    before: tuple[NDArray[np.float64], NDArray[np.float64]]
    after: tuple[NDArray[np.float64], NDArray[np.float64]]
    box_walls: tuple[tuple[tuple[float, float], tuple[float, float]], ...]
    events: tuple[dict[str, Any], ...]
    pushed_state: str

    @property
    def gap_after(self) -> float:
        """Distance between the two footprints at the end (negative: they overlap)."""
        return gap(*self.after)

    @property
    def shoved(self) -> dict[str, Any] | None:
        """The partner's "shoved" event (how far it was pushed and turned), None if it was not touched."""
        return next((e for e in self.events if e["event"] == "shoved"), None)


def _set_scene(world: CellWorld, gap_m: float) -> None:
    """The left shoe sole up at PUSHED_AT heading along x, the right one top up beside it, ``gap_m`` away in +y."""
    x, y = PUSHED_AT
    world.rest_shoe(0, x, y, 0.0, ShoeState.BOTTOM)
    world.rest_shoe(1, x, y + 0.15, 0.0, ShoeState.TOP)
    left, right = world.footprints()
    world.rest_shoe(1, x, y + 0.15 + gap_m - gap(left, right), 0.0, ShoeState.TOP)


def _push_to(side: VisibleSide, ctx: SkillContext, shoe: PerceivedShoe) -> MotionPlan:
    return plan_push(ctx, shoe, side)


def push_into_partner(shoe_type: str, gap_m: float = 0.02, seed: int = 0) -> Meeting:
    """Push the sole-up shoe onto the side that rolls it towards its partner (+y), and report what happened."""
    if not 0.0 <= gap_m <= 0.2:
        raise ValueError(f"gap {gap_m * 1e3:.0f} mm: expected 0 to 200 mm")
    model = load_shoe(shoe_type)
    if not model.has_state(str(ShoeState.BOTTOM)):
        raise ValueError(f"shoe type {model.name!r} has no stable bottom state to push from "
                         f"(stable: {', '.join(sorted(model.stable_states))})")
    meeting = None
    for side in (VisibleSide.INSIDE, VisibleSide.OUTSIDE):
        cell = sim_cell(shoe_type, "top+bottom", seed=seed)
        world = cell.world
        _set_scene(world, gap_m)
        before = world.footprints()
        start = len(world.events)
        cell.run(functools.partial(_push_to, side), "left")
        after = world.footprints()
        meeting = Meeting(shoe_type, (world.snapshot().shoes[0].name, world.snapshot().shoes[1].name),
                          (before[0], before[1]), (after[0], after[1]), tuple(world.box_walls()),
                          tuple(world.events[start:]), str(world.snapshot().shoes[0].state))
        if float(np.mean(after[0][:, 1]) - np.mean(before[0][:, 1])) > 0:  # rolled towards the partner
            return meeting
    assert meeting is not None
    return meeting
