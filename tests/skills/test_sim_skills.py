"""Each skill executed on the simulated arm in the simulated cell, its outcome decided by hal.sim's physics.

The simulator samples physical parameters (friction, compliance, finger force) per contact, so outcomes are
rates. Each case runs six seeded scenes and asserts a rate where the paper reports the transition as
reliable: top -> side for sports (10/10), high heels (9/10) and leather (7/10); side -> top for sports
(9/10), leather and sandals (10/10); bottom -> side for sports (9/10) and sandals (8/10); both placements
(side + side pair, contact over wall C) and the first shoe by contact over wall B. A failure may leave the shoe as it was or over-rotate it past the
target (the paper's failure mode), never show the wrong face. Cases the simulator does not reproduce are
listed with numbers in docs/skills.md (scripts/bench_skills.py --sim-matrix N measures them).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from cell.bench.skill_cell import sim_cell
from domain.perceived import PerceivedShoe
from domain.scene import ShoeState, VisibleSide
from skills.contact_place import plan_contact_place, plan_contact_place_first
from skills.place import first_shoe_x_axis, plan_place_first, plan_place_second
from skills.plan import MotionPlan, SkillContext
from skills.push import plan_push
from skills.results import SkillPlanningError, SkillStatus
from skills.topple import plan_topple_side, plan_topple_top

SEEDS = range(6)
SIDES = (VisibleSide.INSIDE, VisibleSide.OUTSIDE)


def _rate(
    shoe_type: str,
    combo: str,
    make: Callable[[VisibleSide], Callable[[SkillContext, PerceivedShoe], MotionPlan]],
    target: ShoeState,
    check_side: bool,
) -> int:
    successes = 0
    for seed in SEEDS:
        want = SIDES[seed % 2]
        cell = sim_cell(shoe_type, combo, seed=seed)
        try:
            _, result = cell.run(make(want), "left")
        except SkillPlanningError as exc:  # out of reach from where the shoe lies: counts as a failure
            assert exc.status is SkillStatus.PLANNING_FAILURE, exc.message
            continue
        assert result.status is SkillStatus.SUCCESS, result.message
        truth = cell.truth("left")
        if truth.state is target and (not check_side or truth.visible_side is want):
            successes += 1
        elif check_side and truth.state is target:
            raise AssertionError(
                f"seed {seed}: {shoe_type} shows the {truth.visible_side} face, {want} was asked"
            )
    return successes


@pytest.mark.parametrize(("shoe_type", "at_least"), [("sports", 5), ("high_heel", 5), ("leather", 3)])
def test_topple_top_gives_the_side_asked_for(shoe_type: str, at_least: int) -> None:
    n = _rate(
        shoe_type,
        "top+top",
        lambda want: lambda ctx, shoe: plan_topple_top(ctx, shoe, want),
        ShoeState.SIDE,
        check_side=True,
    )
    assert n >= at_least, f"{shoe_type} top -> side {n}/{len(SEEDS)}"


@pytest.mark.parametrize(("shoe_type", "at_least"),
                         [("sports", 4), ("leather", 4), ("sandal", 4), ("high_heel", 3)])
def test_topple_side_gives_the_top_state(shoe_type: str, at_least: int) -> None:
    """High heel: the slender rotation skills/ commands for it (the paper's primitive tips it 1 in 10)."""
    n = _rate(shoe_type, "side+side-io", lambda want: plan_topple_side, ShoeState.TOP, check_side=False)
    assert n >= at_least, f"{shoe_type} side -> top {n}/{len(SEEDS)}"


@pytest.mark.parametrize(("shoe_type", "at_least"), [("sports", 5), ("sandal", 4)])
def test_push_gives_the_side_asked_for(shoe_type: str, at_least: int) -> None:
    n = _rate(
        shoe_type,
        "bottom+bottom",
        lambda want: lambda ctx, shoe: plan_push(ctx, shoe, want),
        ShoeState.SIDE,
        check_side=True,
    )
    assert n >= at_least, f"{shoe_type} bottom -> side {n}/{len(SEEDS)}"


@pytest.mark.parametrize("shoe_type", ["sports", "high_heel", "leather", "sandal"])
def test_side_side_pair_is_packed_by_pick_and_place(shoe_type: str) -> None:
    packed = 0
    for seed in SEEDS:
        cell = sim_cell(shoe_type, "side+side-io", seed=seed)
        first, r1 = cell.run(plan_place_first, "left")
        assert r1.ok, r1.message

        def second_for(ctx, shoe, first=first):  # type: ignore[no-untyped-def]
            return plan_place_second(ctx, shoe, first_shoe_x_axis(first))

        _, r2 = cell.run(second_for, "right")
        assert r2.ok, r2.message
        assert cell.truth("left").in_box and cell.truth("right").in_box
        packed += cell.world.checks()["packed"]
    assert packed >= 4, f"{shoe_type}: {packed}/{len(SEEDS)} pairs packed"


@pytest.mark.parametrize("shoe_type", ["sports", "high_heel", "leather", "sandal"])
def test_contact_place_tips_into_the_box_with_z_towards_b(shoe_type: str) -> None:
    fx = np.array([1.0, 0.0, 0.0])
    good = 0
    for seed in SEEDS:
        cell = sim_cell(shoe_type, "top+top", seed=seed)
        _, result = cell.run(lambda ctx, shoe: plan_contact_place(ctx, shoe, fx), "left")
        assert result.ok, result.message
        truth = cell.truth("left")
        assert float(truth.pose.x_axis @ fx) < -0.7  # X opposite the (given) first shoe's
        good += bool(
            truth.in_box
            and truth.state is ShoeState.SIDE
            and float(truth.pose.z_axis @ cell.world.box.y_axis) > 0.7
        )
    assert good >= 5, f"{shoe_type}: {good}/{len(SEEDS)} tipped in"


@pytest.mark.parametrize("shoe_type", ["sports", "high_heel", "leather", "sandal"])
def test_contact_place_first_tips_into_the_empty_box_sole_to_b_showing_the_wanted_side(shoe_type: str) -> None:
    """The first shoe by contact: over wall B it tips onto its side, sole to B (Z = -Y_box), the face that
    was towards B up."""
    good = 0
    for seed in SEEDS:
        want = SIDES[seed % 2]
        cell = sim_cell(shoe_type, "top+top", seed=seed)
        _, result = cell.run(lambda ctx, shoe, want=want: plan_contact_place_first(ctx, shoe, want), "left")
        assert result.ok, result.message
        truth = cell.truth("left")
        good += bool(truth.in_box and truth.state is ShoeState.SIDE and truth.visible_side is want
                     and float(truth.pose.z_axis @ cell.world.box.y_axis) < -0.7)
    assert good >= 5, f"{shoe_type}: {good}/{len(SEEDS)} tipped in"
