"""A retry is never the same plan: each rule of skills.retry, and the planners that follow it."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from domain.scene import ShoeInScene, ShoeState, VisibleSide
from skills.contact_place import plan_contact_place
from skills.params import SIDE_TOPPLE, SLENDER_SIDE_TOPPLE, TOP_TOPPLE, PushParams
from skills.plan import ArmMotion, MotionPlan, SkillContext
from skills.push import plan_push
from skills.retry import (
    CONTACT_FURTHER_IN,
    CONTACT_LESS_IN,
    MIN_PRESS,
    PUSH_FURTHER,
    TOPPLE_INSET_STEP,
    TOPPLE_PRESS_DEEPER,
    TOPPLE_TURN_STEP,
    MissKind,
    Retry,
    retried_offset,
    retried_push,
    retried_side_topple,
    retried_top_topple,
)
from skills.topple import plan_topple_side, plan_topple_top

SceneContext = Callable[..., tuple[SkillContext, tuple]]
UNCHANGED, OVERDONE = MissKind.UNCHANGED, MissKind.OVERDONE


def test_a_side_topple_that_fell_back_moves_its_contact_in_or_with_the_slender_rotation_presses_deeper() -> None:
    inset, press, overshoot = SIDE_TOPPLE.calibration()
    for n in (1, 2):
        paper = retried_side_topple(SIDE_TOPPLE, Retry(n, UNCHANGED), slender=False)
        assert paper.contact_inset == pytest.approx(inset + n * TOPPLE_INSET_STEP)
        assert (paper.press_depth, paper.overshoot) == (press, overshoot)
    s_inset, s_press, s_over = SLENDER_SIDE_TOPPLE.calibration()
    for n in (1, 2):
        slender = retried_side_topple(SLENDER_SIDE_TOPPLE, Retry(n, UNCHANGED), slender=True)
        assert slender.press_depth == pytest.approx(s_press + n * TOPPLE_PRESS_DEEPER)
        assert slender.overshoot == pytest.approx(s_over + TOPPLE_TURN_STEP)  # one step: more is out of reach
        assert slender.contact_inset == s_inset
    assert retried_side_topple(SIDE_TOPPLE, None, slender=False) is SIDE_TOPPLE


def test_a_topple_that_went_too_far_turns_less_or_presses_less_but_always_a_little() -> None:
    assert retried_side_topple(SIDE_TOPPLE, Retry(1, OVERDONE), slender=False).overshoot == pytest.approx(
        max(0.0, SIDE_TOPPLE.calibration()[2] - TOPPLE_TURN_STEP))
    assert retried_side_topple(SLENDER_SIDE_TOPPLE, Retry(50, OVERDONE), slender=True).press_depth == MIN_PRESS
    _, _, overshoot = TOP_TOPPLE.calibration()
    assert retried_top_topple(TOP_TOPPLE, Retry(2, UNCHANGED)).overshoot == pytest.approx(overshoot + 2 * TOPPLE_TURN_STEP)
    assert retried_top_topple(TOP_TOPPLE, Retry(50, OVERDONE)).press_depth == MIN_PRESS


def test_a_push_sweeps_further_after_any_miss_and_the_contact_drop_moves_its_release() -> None:
    base = PushParams()
    for kind in MissKind:
        assert retried_push(base, Retry(2, kind)).push_past_midline == pytest.approx(
            base.push_past_midline + 2 * PUSH_FURTHER)
    assert retried_offset(0.01, Retry(1, UNCHANGED)) == pytest.approx(0.01 + CONTACT_FURTHER_IN)
    assert retried_offset(0.01, Retry(2, OVERDONE)) == pytest.approx(0.01 - 2 * CONTACT_LESS_IN)


def test_a_retry_counts_from_one() -> None:
    with pytest.raises(ValueError, match="counts from 1"):
        Retry(0, UNCHANGED)


def _ends(plan: MotionPlan) -> np.ndarray:
    return np.array([m.segment.q[-1] for m in plan.steps if isinstance(m, ArmMotion)])


def test_the_planners_make_a_different_motion_for_a_retry(
        context: SceneContext, shoe_in_scene: Callable[..., ShoeInScene]) -> None:
    ctx, (top,) = context(shoe_in_scene(ShoeState.TOP))
    first = plan_topple_top(ctx, top, VisibleSide.OUTSIDE)
    again = plan_topple_top(ctx, top, VisibleSide.OUTSIDE, retry=Retry(1, UNCHANGED))
    assert again.notes["overshoot"] > first.notes["overshoot"]
    assert not np.allclose(_ends(first)[-1], _ends(again)[-1])  # the arc ends elsewhere: a new motion
    ctx, (side,) = context(shoe_in_scene(ShoeState.SIDE, VisibleSide.OUTSIDE))
    side_first = plan_topple_side(ctx, side, params=SIDE_TOPPLE)
    side_again = plan_topple_side(ctx, side, params=SIDE_TOPPLE, retry=Retry(1, UNCHANGED))
    assert side_again.notes["contact_inset"] == pytest.approx(side_first.notes["contact_inset"] + TOPPLE_INSET_STEP)
    assert not np.allclose(_ends(side_first), _ends(side_again))
    ctx, (bottom,) = context(shoe_in_scene(ShoeState.BOTTOM))
    pushed = plan_push(ctx, bottom, VisibleSide.INSIDE)
    further = plan_push(ctx, bottom, VisibleSide.INSIDE, retry=Retry(1, UNCHANGED))
    assert further.notes["push_past_midline"] > pushed.notes["push_past_midline"]
    assert not np.allclose(_ends(pushed), _ends(further))
    ctx, (top,) = context(shoe_in_scene(ShoeState.TOP, x=0.45, y=-0.2))
    fx = np.array([1.0, 0.0, 0.0])
    assert plan_contact_place(ctx, top, fx, 0.01, retry=Retry(1, UNCHANGED)).notes["offset_m"] == pytest.approx(
        0.01 + CONTACT_FURTHER_IN)
