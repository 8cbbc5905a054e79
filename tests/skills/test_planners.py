"""The skill planners on hand-built scenes: geometry of the plans and their refusals."""

from __future__ import annotations

import math
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np
import pytest

from domain.scene import BoxPlacement, Handedness, ShoeState, VisibleSide
from hal.robot import default_robot
from skills.checks import check_plan
from skills.contact_place import plan_contact_place, plan_contact_place_first
from skills.geometry import eq5_grasp_angle
from skills.place import first_shoe_x_axis, plan_place_first, plan_place_second
from skills.plan import ArmMotion, GripperAction, MotionPlan
from skills.push import plan_push
from skills.registry import SKILLS, Selection, SideAfter, SkillRequest
from skills.results import SkillPlanningError, SkillStatus
from skills.topple import plan_topple_side, plan_topple_top

if TYPE_CHECKING:
    from collections.abc import Callable

    from domain.perceived import PerceivedShoe
    from domain.scene import BoxPlacement, ShoeInScene
    from skills.plan import SkillContext

    SceneContext = Callable[..., tuple[SkillContext, tuple[PerceivedShoe, ...]]]

ROBOT = default_robot()


def _tcp(q: np.ndarray) -> np.ndarray:
    return ROBOT.tcp_pose(q)


def _step(plan: MotionPlan, purpose: str) -> ArmMotion:
    return next(s for s in plan.steps if isinstance(s, ArmMotion) and s.purpose == purpose)


def _gripper_before(plan: MotionPlan, purpose: str) -> np.ndarray:
    """TCP pose at the gripper action ``purpose`` (end of the motion before it)."""
    q = None
    for s in plan.steps:
        if isinstance(s, ArmMotion):
            q = s.segment.q[-1]
        elif s.purpose == purpose:
            assert q is not None
            return _tcp(q)
    raise AssertionError(f"no gripper action {purpose!r}")


def test_eq5_by_hand() -> None:
    # Heel (0, 0) -> toe (-1, 1): H0T0 = (1, 0); cross = 1*1 - 0*(-1) = 1, dot = -1 -> atan2(1, -1) = 135 deg.
    assert math.degrees(
        eq5_grasp_angle(np.array([0.0, 0.0, 0.0]), np.array([-1.0, 1.0, 0.0]))
    ) == pytest.approx(135)


def test_first_shoe_grasp_and_placement(
        context: SceneContext, shoe_in_scene: Callable[..., ShoeInScene], scene_box: BoxPlacement) -> None:
    ctx, (shoe,) = context(shoe_in_scene(ShoeState.SIDE, VisibleSide.OUTSIDE))
    plan = plan_place_first(ctx, shoe)
    assert check_plan(plan, ROBOT, box=ctx.perception.box, q_start=ctx.q_current) == []
    grasp = _gripper_before(plan, "grasp the shoe")
    # Grasp at the toe-heel midpoint, 15 mm below the top surface (height W = 0.10 as it lies), yaw of eq. 5.
    assert np.allclose(grasp[:2, 3], shoe.position[:2], atol=1e-4)
    assert grasp[2, 3] == pytest.approx(shoe.height - 0.015, abs=1e-4)
    yaw = math.atan2(grasp[1, 0], grasp[0, 0])
    assert math.sin(yaw - shoe.yaw) == pytest.approx(0.0, abs=1e-4)  # along the heel-toe axis (either way)
    release = _gripper_before(plan, "release the shoe")
    kp = scene_box.keypoints()
    target = kp["P_B"] + (kp["P_C"] - kp["P_B"]) / 3
    assert np.allclose(release[:2, 3], target[:2], atol=1e-4)
    # The shoe turned with the tool: its Z (sole -> upper, along -u now) must be -Y_box after the turn.
    turn = math.atan2(release[1, 0], release[0, 0]) - math.atan2(grasp[1, 0], grasp[0, 0])
    topline = shoe.keypoint("topline") - shoe.position
    across = np.cross([0, 0, 1.0], shoe.x_axis)
    z_now = across * np.sign(topline @ across)
    z_after = np.array(
        [
            math.cos(turn) * z_now[0] - math.sin(turn) * z_now[1],
            math.sin(turn) * z_now[0] + math.cos(turn) * z_now[1],
            0.0,
        ]
    )
    assert z_after @ scene_box.y_axis == pytest.approx(-1.0, abs=1e-6)
    assert plan.expected_state is ShoeState.SIDE
    holds = [s for s in plan.steps if isinstance(s, GripperAction) and s.expect_holding]
    assert len(holds) == 1 and holds[0].close


def test_second_shoe_needs_the_other_side_visible(
        context: SceneContext, shoe_in_scene: Callable[..., ShoeInScene], scene_box: BoxPlacement) -> None:
    # A left shoe showing its outside and a right shoe showing its inside form a pair (eq. 7).
    ctx, (left,) = context(shoe_in_scene(ShoeState.SIDE, VisibleSide.OUTSIDE))
    first = plan_place_first(ctx, left)
    fx = first_shoe_x_axis(first)
    ctx2, (right,) = context(shoe_in_scene(ShoeState.SIDE, VisibleSide.INSIDE, Handedness.RIGHT, yaw=-2.0))
    second = plan_place_second(ctx2, right, fx)
    release = _gripper_before(second, "release the shoe")
    kp = scene_box.keypoints()
    assert np.allclose(release[:2, 3], (kp["P_B"] + 2 * (kp["P_C"] - kp["P_B"]) / 3)[:2], atol=1e-4)
    assert first_shoe_x_axis(second) @ fx == pytest.approx(-1.0, abs=1e-6)
    # The same right shoe showing its outside would end with X along the first shoe's: refused.
    ctx3, (same,) = context(shoe_in_scene(ShoeState.SIDE, VisibleSide.OUTSIDE, Handedness.RIGHT, yaw=-2.0))
    with pytest.raises(SkillPlanningError, match="same side") as err:
        plan_place_second(ctx3, same, fx)
    assert err.value.status is SkillStatus.PRECONDITION_FAILURE


def test_contact_place_over_wall_c(
        context: SceneContext, shoe_in_scene: Callable[..., ShoeInScene], scene_box: BoxPlacement) -> None:
    ctx, (shoe,) = context(shoe_in_scene(ShoeState.TOP))
    fx = np.array([1.0, 0.0, 0.0])
    plan = plan_contact_place(ctx, shoe, fx, offset_m=0.012)
    release = _gripper_before(plan, "release the shoe")
    p_c = scene_box.keypoints()["P_C"]
    assert np.allclose(release[:2, 3], (p_c + 0.012 * scene_box.y_axis)[:2], atol=1e-4)
    # Sole just above the rim: TCP = rim + (H - grasp depth) + rim gap.
    assert release[2, 3] == pytest.approx(p_c[2] + shoe.height - 0.015 + 0.004, abs=1e-4)
    assert first_shoe_x_axis(plan) @ fx == pytest.approx(-1.0, abs=1e-6)
    assert _step(plan, "lower into place").contact


def test_contact_place_heads_along_the_box_whatever_the_first_shoes_estimated_yaw(
        context: SceneContext, shoe_in_scene: Callable[..., ShoeInScene], scene_box: BoxPlacement) -> None:
    """The first shoe says which way round; the box, measured better, says the heading."""
    ctx, (shoe,) = context(shoe_in_scene(ShoeState.TOP))
    for skew in (-0.08, 0.08):
        fx = np.array([np.cos(skew), np.sin(skew), 0.0])  # a first shoe perceived 4.6 deg off the box axis
        x_after = first_shoe_x_axis(plan_contact_place(ctx, shoe, fx))
        assert x_after @ -scene_box.x_axis == pytest.approx(1.0, abs=1e-6)
    x_after = first_shoe_x_axis(plan_contact_place(ctx, shoe, -fx))
    assert x_after @ scene_box.x_axis == pytest.approx(1.0, abs=1e-6)


@pytest.mark.parametrize("want", [VisibleSide.INSIDE, VisibleSide.OUTSIDE])
@pytest.mark.parametrize("hand", [Handedness.LEFT, Handedness.RIGHT])
def test_contact_place_first_drops_over_wall_b_the_way_that_leaves_the_wanted_side_up(
        want: VisibleSide, hand: Handedness, context: SceneContext, shoe_in_scene: Callable[..., ShoeInScene],
        scene_box: BoxPlacement) -> None:
    """The face towards wall B turns up as the shoe tips in: of the two headings along the box, the one
    that puts the wanted face there (its outside keypoint towards +Y_box for the outside)."""
    ctx, (shoe,) = context(shoe_in_scene(ShoeState.TOP, hand=hand))
    plan = plan_contact_place_first(ctx, shoe, want, offset_m=0.012)
    release = _gripper_before(plan, "release the shoe")
    p_b = scene_box.keypoints()["P_B"]
    assert np.allclose(release[:2, 3], (p_b - 0.012 * scene_box.y_axis)[:2], atol=1e-4)
    assert _step(plan, "lower into place").contact
    assert plan.expected_state is ShoeState.SIDE and plan.expected_visible is want
    x_after = first_shoe_x_axis(plan)
    assert abs(float(x_after @ scene_box.x_axis)) == pytest.approx(1.0, abs=1e-6)
    # Where the outside faces once the shoe is turned to x_after: +Y_box (wall B) leaves the outside up.
    y_after = np.cross([0.0, 0.0, 1.0], x_after)  # the shoe's Y, flat on the table
    outside_towards_b = float(hand.outside_sign * y_after @ scene_box.y_axis) > 0
    assert outside_towards_b is (want is VisibleSide.OUTSIDE)


def test_contact_place_first_needs_an_empty_box_and_a_top_shoe(
        context: SceneContext, shoe_in_scene: Callable[..., ShoeInScene]) -> None:
    ctx, (shoe, side) = context(shoe_in_scene(ShoeState.TOP), shoe_in_scene(ShoeState.SIDE, VisibleSide.OUTSIDE))
    in_box = replace(ctx, perception=replace(ctx.perception, shoes=(shoe,), shoes_in_box=(side,)))
    with pytest.raises(SkillPlanningError, match="needs an empty box, it holds 1") as err:
        plan_contact_place_first(in_box, shoe, VisibleSide.OUTSIDE)
    assert err.value.status is SkillStatus.PRECONDITION_FAILURE
    with pytest.raises(SkillPlanningError, match="needs a top-state shoe"):
        plan_contact_place_first(ctx, side, VisibleSide.OUTSIDE)


@pytest.mark.parametrize("want", [VisibleSide.INSIDE, VisibleSide.OUTSIDE])
def test_push_direction_follows_the_wanted_side(
        want: VisibleSide, context: SceneContext, shoe_in_scene: Callable[..., ShoeInScene]) -> None:
    ctx, (shoe,) = context(shoe_in_scene(ShoeState.BOTTOM))
    plan = plan_push(ctx, shoe, want)
    push = _step(plan, "push across the shoe")
    a, b = _tcp(push.segment.q[0])[:3, 3], _tcp(push.segment.q[-1])[:3, 3]
    d = (b - a) / np.linalg.norm(b - a)
    # The push goes from the wanted face towards the other one (which lands on the table).
    towards_other = shoe.keypoint(str(want.opposite())) - shoe.keypoint(str(want))
    assert d @ towards_other / np.linalg.norm(towards_other[:2]) > 0.99
    assert abs(a[2] - b[2]) < 1e-3 and push.contact
    assert plan.expected_visible is want


@pytest.mark.parametrize("want", [VisibleSide.INSIDE, VisibleSide.OUTSIDE])
def test_topple_top_tips_towards_the_other_face(
        want: VisibleSide, context: SceneContext, shoe_in_scene: Callable[..., ShoeInScene]) -> None:
    ctx, (shoe,) = context(shoe_in_scene(ShoeState.TOP))
    plan = plan_topple_top(ctx, shoe, want)
    arc = _step(plan, "rotate the gripper about its base")
    start, end = _tcp(arc.segment.q[0]), _tcp(arc.segment.q[-1])
    other = shoe.keypoint(str(want.opposite())) - shoe.position
    assert (end[:3, 3] - start[:3, 3]) @ other > 0
    # The tool starts tilted by beta of eq. 12 (+ the calibrated contact inset) and turns by about alpha.
    tilt0 = math.acos(-start[2, 2])
    assert 0.0 < tilt0 < plan.notes["beta_max"]
    assert plan.expected_state is ShoeState.SIDE and plan.expected_visible is want


def test_topple_side_tips_towards_the_sole_and_refuses_the_upper(
        context: SceneContext, shoe_in_scene: Callable[..., ShoeInScene]) -> None:
    ctx, (shoe,) = context(shoe_in_scene(ShoeState.SIDE, VisibleSide.OUTSIDE))
    plan = plan_topple_side(ctx, shoe)
    arc = _step(plan, "rotate the gripper about its base")
    start, end = _tcp(arc.segment.q[0])[:3, 3], _tcp(arc.segment.q[-1])[:3, 3]
    to_upper = shoe.keypoint("topline") - shoe.position
    assert (end - start) @ to_upper < 0
    assert plan.expected_state is ShoeState.TOP
    assert plan.notes["beta"] <= plan.notes["beta_max"]
    with pytest.raises(SkillPlanningError, match="towards its sole"):
        plan_topple_side(ctx, shoe, direction=to_upper)


def test_wrong_state_is_a_precondition_failure(
        context: SceneContext, shoe_in_scene: Callable[..., ShoeInScene]) -> None:
    ctx, (top,) = context(shoe_in_scene(ShoeState.TOP))
    for call in (
        lambda: plan_place_first(ctx, top),
        lambda: plan_push(ctx, top, VisibleSide.INSIDE),
        lambda: plan_topple_side(ctx, top),
    ):
        with pytest.raises(SkillPlanningError) as err:
            call()
        assert err.value.status is SkillStatus.PRECONDITION_FAILURE


def test_unreachable_box_is_a_planning_failure(
        context: SceneContext, shoe_in_scene: Callable[..., ShoeInScene]) -> None:
    far = BoxPlacement((1.3, 0.3, 0.0), 0.0, (0.30, 0.22, 0.11))
    ctx, (shoe,) = context(shoe_in_scene(ShoeState.SIDE, VisibleSide.OUTSIDE), box=far)
    with pytest.raises(SkillPlanningError, match="unreachable") as err:
        plan_place_first(ctx, shoe)
    assert err.value.status is SkillStatus.PLANNING_FAILURE


def test_nan_perception_is_refused(context: SceneContext, shoe_in_scene: Callable[..., ShoeInScene]) -> None:
    ctx, (shoe,) = context(shoe_in_scene(ShoeState.SIDE, VisibleSide.OUTSIDE))
    kp = shoe.keypoints.copy()
    kp[0, 0] = np.nan
    with pytest.raises(SkillPlanningError, match="NaN") as err:
        plan_place_first(ctx, replace(shoe, keypoints=kp))
    assert err.value.status is SkillStatus.PRECONDITION_FAILURE
    with pytest.raises(SkillPlanningError, match="q_current"):
        plan_topple_side(replace(ctx, q_current=np.full(6, np.nan)), shoe)


def test_every_registry_record_plans_its_own_skill_from_its_own_params_type(
        context: SceneContext, shoe_in_scene: Callable[..., ShoeInScene]) -> None:
    """A record's planner, called as the station calls it (the record's params from the tree's), makes a plan
    named as the skill, for a shoe in the state the record says it takes."""
    tree = {"speed_scale": 0.5, "grip_pressure": 0.7, "contact_offset_m": 0.012, "side_topple": "paper"}
    assert set(SKILLS) == {"push", "topple_side", "topple_top", "place_first", "place_second", "contact_place",
                           "contact_place_first", "take_out", "separate", "go_home"}
    for name, spec in SKILLS.items():
        state = spec.state or ShoeState.SIDE
        second = spec.selection is Selection.LAST_INTO_BOX
        side = None if state is not ShoeState.SIDE else VisibleSide.INSIDE if second else VisibleSide.OUTSIDE
        if spec.selection is Selection.MISPLACED_IN_BOX:  # any shoe in the box will do
            ctx, (shoe,) = context(shoe_in_scene(state, side, x=0.55, y=0.27, yaw=0.0))
            first_x = None
        elif second:  # a right shoe showing the side opposite the first one's (test_second_shoe_needs_...)
            ctx, (shoe,) = context(shoe_in_scene(state, side, Handedness.RIGHT, yaw=-2.0))
            ctx1, (left,) = context(shoe_in_scene(ShoeState.SIDE, VisibleSide.OUTSIDE))
            first_x = first_shoe_x_axis(plan_place_first(ctx1, left))
        else:
            ctx, (shoe,) = context(shoe_in_scene(state, side))
            first_x = None
        want = VisibleSide.INSIDE if spec.outcome.side is SideAfter.CHOSEN else None
        params = spec.params_from(tree)
        assert isinstance(params, spec.params_type)
        assert params.speed_scale == 0.5, name  # every planner gets the tree's speed
        plan = spec.plan(ctx, SkillRequest(None if spec.selection is Selection.NONE else shoe, want, first_x), params)
        assert plan.skill == name
        assert plan.expected_state is (spec.outcome.state or (None if spec.state is None and spec.selection is
                                                              Selection.NONE else shoe.state)), name


def test_a_record_that_needs_a_shoe_refuses_a_request_without_one(
        context: SceneContext, shoe_in_scene: Callable[..., ShoeInScene]) -> None:
    ctx, _ = context(shoe_in_scene(ShoeState.BOTTOM))
    for name, spec in SKILLS.items():
        if spec.selection is Selection.NONE:
            continue
        with pytest.raises(SkillPlanningError, match=f"{name}: no shoe") as err:
            spec.plan(ctx, SkillRequest(), spec.params_from(
                {"speed_scale": 1.0, "grip_pressure": 1.0, "contact_offset_m": 0.01, "side_topple": "auto"}))
        assert err.value.status is SkillStatus.PRECONDITION_FAILURE


def test_topple_params_left_unset_take_the_calibrated_defaults(
        context: SceneContext, shoe_in_scene: Callable[..., ShoeInScene]) -> None:
    from skills.params import SIDE_TOPPLE, TOP_TOPPLE, ToppleParams

    assert (
        ToppleParams(speed_scale=0.3)
        .with_defaults({"contact_inset": 0.02, "press_depth": 0.0, "overshoot": 0.1})
        .contact_inset
        == 0.02
    )
    ctx, (shoe,) = context(shoe_in_scene(ShoeState.TOP))
    a = plan_topple_top(ctx, shoe, VisibleSide.INSIDE, ToppleParams())
    b = plan_topple_top(ctx, shoe, VisibleSide.INSIDE, TOP_TOPPLE)
    assert np.allclose(a.motions[-2].segment.q, b.motions[-2].segment.q)
    assert SIDE_TOPPLE.overshoot != TOP_TOPPLE.overshoot


def test_topple_side_turns_a_slender_section_further_onto_its_flat_face(
        context: SceneContext, shoe_in_scene: Callable[..., ShoeInScene]) -> None:
    """A shoe lying on its side 125 mm across and 74 mm up (a high heel) gets the slender rotation:
    contact further in, pressed deeper, turned further; a squat one (sports, 108 x 100) the paper's."""
    from skills.params import SIDE_DEFAULTS, SLENDER_SIDE_DEFAULTS, ToppleParams

    ctx, (shoe,) = context(shoe_in_scene(ShoeState.SIDE, VisibleSide.OUTSIDE))
    slender = replace(shoe, width=0.125, height=0.074)
    paper, ours = plan_topple_side(ctx, shoe), plan_topple_side(ctx, slender)
    for plan, expected in ((paper, SIDE_DEFAULTS), (ours, SLENDER_SIDE_DEFAULTS)):
        assert {k: plan.notes[k] for k in expected} == pytest.approx(expected)
    assert ours.notes["theta"] > math.radians(54.5) > paper.notes["theta"]

    def turned(plan: MotionPlan) -> float:
        arc = _step(plan, "rotate the gripper about its base")
        a, b = _tcp(arc.segment.q[0])[:3, 2], _tcp(arc.segment.q[-1])[:3, 2]
        return math.acos(float(np.clip(a @ b, -1.0, 1.0)))

    assert turned(ours) > turned(paper) + math.radians(20)
    explicit = plan_topple_side(ctx, slender, params=ToppleParams(overshoot=0.3))
    assert explicit.notes["overshoot"] == pytest.approx(0.3)  # a caller's value wins over the defaults


def test_the_shoe_types_side_rotation_overrides_the_sections_choice(
        context: SceneContext, shoe_in_scene: Callable[..., ShoeInScene]) -> None:
    """``ToppleParams.side_rotation`` (a tree's side_topple): paper or slender whatever the section; auto by it."""
    from skills.params import SIDE_DEFAULTS, SLENDER_SIDE_DEFAULTS, SideRotation, ToppleParams
    from skills.topple import side_defaults

    ctx, (shoe,) = context(shoe_in_scene(ShoeState.SIDE, VisibleSide.OUTSIDE))
    slender = replace(shoe, width=0.125, height=0.074)
    for section, rotation, expected in ((slender, "paper", SIDE_DEFAULTS), (shoe, "slender", SLENDER_SIDE_DEFAULTS),
                                        (slender, "auto", SLENDER_SIDE_DEFAULTS), (shoe, "auto", SIDE_DEFAULTS)):
        plan = plan_topple_side(ctx, section, params=ToppleParams(side_rotation=SideRotation(rotation)))
        assert {k: plan.notes[k] for k in expected} == pytest.approx(expected), (rotation, section.width)
    assert side_defaults(0.125, 0.074, SideRotation.PAPER) is SIDE_DEFAULTS
    with pytest.raises(ValueError, match="side_rotation: expected one of auto, paper, slender, got 'thin'"):
        ToppleParams(side_rotation="thin")  # type: ignore[arg-type]
