"""Skills feel contact: a push or topple that touched nothing says so instead of success (#16, item 1).

The force is the section physics' (hal/sim/section.py): the finger's spring pulls on the shoe it
pushes, and that pull is what the arm's state reports at the end of the motion (``contact_force_n``,
what a UR5e's flange sensor measures). The measured failure this pins: a push planned on a height read
high passed over the shoe and reported success; only the next perception noticed.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from cell.bench.skill_cell import SimCell, sim_cell
from domain.perceived import PerceivedShoe
from domain.scene import ShoeState, VisibleSide
from hal.messages import JointState
from skills.executor import CONTACT_FORCE_MIN_N, execute_plan
from skills.plan import MotionPlan, SkillContext
from skills.push import plan_push
from skills.results import SkillStatus
from skills.topple import plan_topple_top

pytestmark = pytest.mark.slow


def _push(misread_height_m: float) -> tuple[SimCell, MotionPlan, object]:
    """A bottom->side push planned for the bottom shoe, on its height as perceived plus ``misread_height_m``."""
    cell = sim_cell("sports", "side+bottom", seed=2)
    bottom = next(s.name for s in cell.world.snapshot().shoes if s.state is ShoeState.BOTTOM)

    def plan_for(ctx: SkillContext, shoe: PerceivedShoe) -> MotionPlan:
        raised = replace(shoe, height=shoe.height + misread_height_m,
                         keypoints=shoe.keypoints + np.array([0.0, 0.0, misread_height_m]))
        return plan_push(ctx, raised, VisibleSide.INSIDE)

    plan, result = cell.run(plan_for, bottom)
    return cell, plan, (bottom, result)


def test_a_push_over_a_shoe_read_too_high_reports_no_contact_and_still_retreats() -> None:
    cell, plan, (bottom, result) = _push(misread_height_m=0.08)
    assert result.status is SkillStatus.NO_CONTACT, result.message
    assert "push across the shoe" in result.message and "touched nothing" in result.message
    assert f"expected at least {CONTACT_FORCE_MIN_N:g} N from the shoe's side" in result.message
    assert cell.truth(bottom).state is ShoeState.BOTTOM  # the shoe was not moved
    final = cell.arm.read_state()
    assert np.max(np.abs(np.asarray(final.q) - plan.q_final)) < 0.02  # the plan ran to its end: retreated


def test_the_same_push_on_the_true_height_is_felt_and_succeeds() -> None:
    cell, _, (bottom, result) = _push(misread_height_m=0.0)
    assert result.status is SkillStatus.SUCCESS, result.message
    felt = [e["force_n"] for e in cell.world.events if e["event"] == "contact" and e["shoe"] == bottom]
    assert felt and max(felt) >= CONTACT_FORCE_MIN_N


def test_a_topple_felt_on_the_shoe_succeeds() -> None:
    cell = sim_cell("sports", "top+top", seed=0)
    _, result = cell.run(lambda ctx, shoe: plan_topple_top(ctx, shoe, VisibleSide.INSIDE), "left")
    assert result.status is SkillStatus.SUCCESS, result.message


class _Unmeasured:
    """An arm that reports no contact force (contact_force_n None): it cannot say, so nothing is judged."""

    def __init__(self, cell: SimCell) -> None:
        self.arm = cell.arm

    def __getattr__(self, name: str) -> object:
        return getattr(self.arm, name)

    def execute(self, trajectory: object, timeout: float | None = None) -> JointState:
        return replace(self.arm.execute(trajectory, timeout), contact_force_n=None)  # type: ignore[arg-type]


def test_an_arm_that_measures_no_force_is_not_judged() -> None:
    cell = sim_cell("sports", "side+bottom", seed=2)
    ctx = cell.context()
    bottom = next(s for s in ctx.perception.shoes if s.state is ShoeState.BOTTOM)
    raised = replace(bottom, height=bottom.height + 0.08, keypoints=bottom.keypoints + np.array([0.0, 0.0, 0.08]))
    result = execute_plan(plan_push(ctx, raised, VisibleSide.INSIDE), _Unmeasured(cell), cell.gripper)  # type: ignore[arg-type]
    assert result.status is SkillStatus.SUCCESS  # as before contact sensing: the next perception judges it


def test_the_arm_state_carries_the_force_and_refuses_a_negative_one() -> None:
    state = JointState(q=(0.0,) * 6, contact_force_n=3.25)
    assert JointState.from_json(state.to_json()).contact_force_n == 3.25
    assert "contact_force_n" not in JointState(q=(0.0,) * 6).to_json()
    from hal.messages import MessageError

    with pytest.raises(MessageError, match="contact_force_n"):
        JointState(q=(0.0,) * 6, contact_force_n=-1.0)
    with pytest.raises(MessageError, match="contact_force_n"):
        JointState(q=(0.0,) * 6, contact_force_n=float("nan"))
