"""speed_scale and grip_pressure reach the plans: push and contact_place take their time from the speed, the
grasp of every pick closes at the parameters' pressure, and the simulated gripper receives it."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
import pytest

from cell.bench.skill_cell import sim_cell
from domain.scene import ShoeState, VisibleSide
from hal.messages import GripperCommand
from skills.contact_place import plan_contact_place
from skills.params import ContactPlaceParams, PickPlaceParams, PushParams, ToppleParams
from skills.place import first_shoe_x_axis, plan_place_first, plan_place_second
from skills.plan import GripperAction, MotionPlan
from skills.push import plan_push
from skills.topple import plan_topple_side, plan_topple_top

if TYPE_CHECKING:
    from collections.abc import Callable

    from domain.perceived import PerceivedShoe
    from domain.scene import ShoeInScene
    from skills.plan import SkillContext

    SceneContext = Callable[..., tuple[SkillContext, tuple[PerceivedShoe, ...]]]

FX = np.array([1.0, 0.0, 0.0])


def closes(plan: MotionPlan) -> list[GripperAction]:
    return [s for s in plan.steps if isinstance(s, GripperAction) and s.close]


def test_a_slower_speed_scale_gives_push_and_contact_place_longer_plans(
        context: SceneContext, shoe_in_scene: Callable[..., ShoeInScene]) -> None:
    ctx, (bottom,) = context(shoe_in_scene(ShoeState.BOTTOM))
    push = {s: plan_push(ctx, bottom, VisibleSide.INSIDE, PushParams(speed_scale=s)) for s in (0.5, 1.0)}
    ctx, (top,) = context(shoe_in_scene(ShoeState.TOP))
    contact = {s: plan_contact_place(ctx, top, FX, params=ContactPlaceParams(speed_scale=s)) for s in (0.5, 1.0)}
    for plans in (push, contact):
        assert plans[0.5].robot_time_s > plans[1.0].robot_time_s + 0.5, {s: p.robot_time_s for s, p in plans.items()}
        # The same motions, each one slower (the gripper's settle time does not scale).
        slow, fast = ([s.duration for s in p.steps] for p in (plans[0.5], plans[1.0]))
        assert len(slow) == len(fast) and all(a >= b - 1e-9 for a, b in zip(slow, fast, strict=True))


def test_every_grasp_closes_at_the_parameters_pressure_and_tips_at_full_supply(
        context: SceneContext, shoe_in_scene: Callable[..., ShoeInScene]) -> None:
    ctx, (side,) = context(shoe_in_scene(ShoeState.SIDE, VisibleSide.OUTSIDE))
    first = plan_place_first(ctx, side, PickPlaceParams(grip_pressure=0.35))
    ctx2, (other,) = context(shoe_in_scene(ShoeState.SIDE, VisibleSide.INSIDE))
    second = plan_place_second(ctx2, other, -first_shoe_x_axis(first), PickPlaceParams(grip_pressure=0.35))
    ctx3, (top,) = context(shoe_in_scene(ShoeState.TOP))
    contact = plan_contact_place(ctx3, top, FX, params=ContactPlaceParams(grip_pressure=0.35))
    for plan in (first, second, contact):
        (grasp,) = closes(plan)
        assert (grasp.purpose, grasp.pressure, grasp.expect_holding) == ("grasp the shoe", 0.35, True)
    assert closes(plan_place_first(ctx, side))[0].pressure == 1.0  # the default: full supply
    ctx4, (bottom,) = context(shoe_in_scene(ShoeState.BOTTOM))
    tips = [plan_push(ctx4, bottom, VisibleSide.INSIDE), plan_topple_top(ctx3, top, VisibleSide.INSIDE),
            plan_topple_side(ctx, side, params=ToppleParams())]
    assert {a.pressure for p in tips for a in closes(p)} == {1.0}


@pytest.mark.parametrize("bad", [0.0, -0.2, 1.5, math.nan])
def test_a_grip_pressure_outside_the_supply_is_refused(bad: float) -> None:
    with pytest.raises(ValueError, match=r"grip_pressure must be a supply fraction in \(0, 1\], got"):
        PickPlaceParams(grip_pressure=bad)
    with pytest.raises(ValueError, match="grip_pressure"):
        ContactPlaceParams(grip_pressure=bad)


def test_the_simulated_gripper_receives_the_grasp_pressure() -> None:
    cell = sim_cell("sports", "side+side-io", seed=0)
    _plan, result = cell.run(lambda c, s: plan_place_first(c, s, PickPlaceParams(grip_pressure=0.45)),
                            "left")
    assert result.ok, result.message
    assert [(c.close, c.pressure) for c in cell.gripper.commands] == [(False, 1.0), (True, 0.45), (False, 1.0)]
    assert all(isinstance(c, GripperCommand) for c in cell.gripper.commands)
