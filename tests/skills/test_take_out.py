"""take_out and separate: set-down spots, grasps off a wall, the planners, and the whole loop in the simulator."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np
import pytest

from cell.bench.skill_cell import sim_cell
from cell.runtime.pairs import pack_pair
from cell.station import DirectStation
from domain.catalogue import load_shoe
from domain.scene import Handedness, ShoeInScene, ShoePose, ShoeState, VisibleSide, rotation_x
from hal.robot import default_robot
from hal.sim.world import CellWorld
from skills.pick import grasp_clear_of_walls
from skills.plan import ArmMotion, GripperAction, SkillContext
from skills.results import SkillPlanningError, SkillStatus
from skills.take_out import (
    DEFAULT_TAKE_OUT,
    TakeOutParams,
    box_footprint,
    footprint,
    gap,
    plan_separate,
    plan_take_out,
    rectangle,
)
from trees.loader import load_tree

SceneContext = Callable[..., tuple[SkillContext, tuple]]

FIRST_AT_B = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])
"""A left shoe on its side with its sole towards wall B (Z = -Y_box): the first shoe where it belongs."""
SAME_SIDE_AT_C = np.array([[-1.0, 0, 0], [0, 0, -1.0], [0, -1.0, 0]])
"""A right shoe against wall C turned over: it shows the same side as the first one (the pair is not packed)."""


def test_gap_is_the_distance_of_separated_rectangles_and_negative_when_they_overlap() -> None:
    a = rectangle(np.array([0.0, 0.0]), 0.0, 1.0, 1.0)
    assert gap(a, rectangle(np.array([1.5, 0.0]), 0.0, 1.0, 1.0)) == pytest.approx(0.5)
    assert gap(a, rectangle(np.array([0.5, 0.5]), np.pi / 4, 1.0, 1.0)) < 0.0
    assert gap(a, rectangle(np.array([0.0, -2.5]), np.pi / 2, 2.0, 0.5)) == pytest.approx(1.0)


def _boxed(shoe: ShoeInScene) -> ShoeInScene:
    return replace(shoe, in_box=True)


def test_a_shoe_in_the_box_is_set_down_clear_of_everything_as_it_lay(
        context: SceneContext, shoe_in_scene: Callable[..., ShoeInScene]) -> None:
    boxed = _boxed(shoe_in_scene(ShoeState.SIDE, VisibleSide.OUTSIDE, x=0.55, y=0.25, yaw=np.pi))
    other = shoe_in_scene(ShoeState.TOP, None, Handedness.RIGHT, x=0.45, y=-0.20, yaw=0.3)
    ctx, (table_shoe,) = context(boxed, other)
    (shoe,) = ctx.perception.shoes_in_box
    plan = plan_take_out(ctx, shoe)
    assert plan.skill == "take_out"
    assert (plan.expected_state, plan.expected_visible) == (ShoeState.SIDE, VisibleSide.OUTSIDE)
    spot = np.array([plan.notes["spot_x"], plan.notes["spot_y"]])
    (x0, x1), (y0, y1) = DEFAULT_TAKE_OUT.work_area
    assert x0 <= spot[0] <= x1 and y0 <= spot[1] <= y1
    assert gap(footprint(shoe, spot), footprint(table_shoe)) >= DEFAULT_TAKE_OUT.clearance
    assert gap(footprint(shoe, spot), box_footprint(ctx.perception.box)) >= DEFAULT_TAKE_OUT.clearance
    grasps = [s for s in plan.steps if isinstance(s, GripperAction)]
    assert [(g.close, g.expect_holding) for g in grasps] == [(False, None), (True, True), (False, None)]
    motions = {m.purpose: m for m in plan.steps if isinstance(m, ArmMotion)}
    robot = default_robot()
    at_grasp = robot.tcp_pose(motions["descend onto the shoe"].segment.q[-1])
    at_release = robot.tcp_pose(motions["lower into place"].segment.q[-1])
    np.testing.assert_allclose(at_release[:2, 3], spot, atol=1e-3)
    np.testing.assert_allclose(at_release[:3, :3], at_grasp[:3, :3], atol=1e-3)  # neither turned nor rolled
    assert "carry over the table" in motions and motions["carry over the table"].holding_depth > 0


def test_no_free_spot_is_a_planning_failure_that_says_so(
        context: SceneContext, shoe_in_scene: Callable[..., ShoeInScene]) -> None:
    boxed = _boxed(shoe_in_scene(ShoeState.TOP, None, x=0.55, y=0.27, yaw=0.0))
    ctx, _ = context(boxed, shoe_in_scene(ShoeState.TOP, None, Handedness.RIGHT, x=0.45, y=-0.2))
    cramped = TakeOutParams(work_area=((0.44, 0.46), (-0.21, -0.19)))  # only where the other shoe lies
    with pytest.raises(SkillPlanningError, match="no spot of the work area") as err:
        plan_take_out(ctx, ctx.perception.shoes_in_box[0], cramped)
    assert err.value.status is SkillStatus.PLANNING_FAILURE


@pytest.mark.parametrize("bad", [{"work_area": ((0.6, 0.4), (0.0, 0.1))}, {"clearance": -0.01},
                                 {"grid": 1}, {"max_grasp_shift": float("nan")}])
def test_bad_take_out_parameters_are_refused_by_name(bad: dict[str, object]) -> None:
    with pytest.raises(ValueError, match=next(iter(bad))):
        TakeOutParams(**bad)  # type: ignore[arg-type]


def test_a_shoe_against_a_wall_is_grasped_a_little_off_centre_so_the_fingers_clear_the_wall(
        context: SceneContext, shoe_in_scene: Callable[..., ShoeInScene]) -> None:
    ctx, _ = context(shoe_in_scene(ShoeState.TOP, None))
    box = ctx.perception.box
    assert box is not None
    y_c = box.center[1] - box.size[1] / 2
    (shoe,) = ctx.perception.shoes
    middle = replace(shoe, position=np.array([box.center[0], box.center[1], 0.0]))
    np.testing.assert_allclose(grasp_clear_of_walls(middle, box, DEFAULT_TAKE_OUT), middle.position[:2])
    near_c = replace(shoe, position=np.array([box.center[0], y_c + 0.020, 0.0]))
    moved = grasp_clear_of_walls(near_c, box, DEFAULT_TAKE_OUT)
    assert moved[0] == pytest.approx(box.center[0])
    assert 0.0 < moved[1] - near_c.position[1] <= DEFAULT_TAKE_OUT.max_grasp_shift + 1e-9
    # Beside the box, just outside wall C (a shoe the drop threw back): away from the box, as far as needed.
    outside_c = replace(shoe, position=np.array([box.center[0], y_c - 0.004 - 0.010, 0.0]))
    away = grasp_clear_of_walls(outside_c, box, DEFAULT_TAKE_OUT)
    assert away[0] == pytest.approx(box.center[0])
    assert outside_c.position[1] - away[1] == pytest.approx(0.025 + 0.003 + 0.002 - 0.010)
    far = replace(shoe, position=np.array([box.center[0], y_c - 0.2, 0.0]))
    np.testing.assert_allclose(grasp_clear_of_walls(far, box, DEFAULT_TAKE_OUT), far.position[:2])


def test_a_shoe_grasped_off_its_midpoint_is_set_down_with_its_midpoint_on_the_target(
        context: SceneContext, shoe_in_scene: Callable[..., ShoeInScene]) -> None:
    """The carry turns the grasp offset with the shoe: the TCP releases off the target by the turned offset."""
    from skills.pick import add_pick
    from skills.place import add_place
    from skills.plan import PlanBuilder

    ctx, (shoe,) = context(shoe_in_scene(ShoeState.TOP, None, yaw=0.0))
    builder = PlanBuilder(ctx, "take_out", 1.0)
    at = np.asarray(shoe.position, dtype=float)[:2] + np.array([0.0, 0.02])
    grasp = add_pick(builder, shoe, DEFAULT_TAKE_OUT, 0.3, at)
    assert grasp.offset == pytest.approx((0.0, 0.02))
    add_place(builder, grasp, np.pi / 2, np.array([0.45, -0.1, 0.0]), 0.2, DEFAULT_TAKE_OUT, 0.3, contact=False)
    release = next(m for m in reversed(builder.steps) if isinstance(m, ArmMotion) and m.purpose == "lower into place")
    tcp = default_robot().tcp_pose(release.segment.q[-1])
    np.testing.assert_allclose(tcp[:2, 3], [0.45 - 0.02, -0.1], atol=1e-4)  # (0, 0.02) turned a quarter: (-0.02, 0)


def _put_in_box(world: CellWorld, index: int, rotation: np.ndarray, against_c: bool) -> None:
    """Shoe ``index`` at rest on the box floor, against wall C (or B), by its own hull."""
    box = world.box
    world.place_shoe(index, ShoePose.from_matrix(np.array(box.center, dtype=float), rotation))
    hull = world._world_hull(world._shoes[index])
    wall_y = box.center[1] + (-1 if against_c else 1) * (box.size[1] / 2 - 0.003)
    dy = wall_y - (hull[:, 1].min() if against_c else hull[:, 1].max())
    position = np.array([box.center[0], box.center[1] + dy, 0.001 - hull[:, 2].min()])
    world.place_shoe(index, ShoePose.from_matrix(position, rotation), in_box=True)


@pytest.mark.parametrize("shoe_type", ["sports", "leather", "sandal"])
def test_take_out_in_the_simulator_sets_the_shoe_down_on_its_side_and_leaves_the_first(shoe_type: str) -> None:
    for seed in range(3):
        cell = sim_cell(shoe_type, "side+side-io", seed=seed)
        _put_in_box(cell.world, 0, FIRST_AT_B, against_c=False)
        _put_in_box(cell.world, 1, SAME_SIDE_AT_C, against_c=True)
        assert not cell.world.checks()["packed"]
        before = cell.truth("right")
        assert before.in_box and before.state is ShoeState.SIDE
        _, result = cell.run(plan_take_out, "right")
        assert result.ok, result.message
        after, first = cell.truth("right"), cell.truth("left")
        assert not after.in_box and not after.held
        assert (after.state, after.visible_side) == (before.state, before.visible_side), seed
        assert first.in_box and first.state is ShoeState.SIDE


@pytest.mark.parametrize("perception", ["oracle", "keypointnet"])
def test_a_shoe_sole_up_in_the_box_is_taken_out_and_the_pair_packed(perception: str) -> None:
    """The whole loop on the simulated station: the tree takes the shoe out, pushes it onto its side and
    places both (with the camera too: perception must see the shoe in the box and the one set down)."""
    model = load_shoe("sports")
    for seed in range(3):
        station = DirectStation.create("sports", model.default_box, seed=seed, perception=perception)
        try:
            station.world.reset("top+side", seed=seed)
            top = next(i for i, s in enumerate(station.world.snapshot().shoes) if s.state is ShoeState.TOP)
            _put_in_box(station.world, top, rotation_x(np.pi), against_c=True)
            assert station.world.snapshot().shoes[top].state is ShoeState.BOTTOM
            summary = pack_pair(station, load_tree("sports"), "top+side", seed, reset=False)
        finally:
            station.close()
        assert summary["success"], (seed, summary.get("failure"))
        skills = [s["skill"] for s in summary["steps"]]
        assert skills[0] == "take_out" and skills.count("take_out") == 1, skills
        assert skills[-2:] == ["place_first", "place_second"], skills


def _touching_pair(station: DirectStation, seed: int) -> None:
    """top+side with the side shoe moved against the top one's flank (their footprints 2 mm apart), on the
    flank where the perceived footprints touch too (a side shoe's toe-heel midpoint, which perception
    measures, lies off its footprint's centre, towards its sole)."""
    from behaviours.decisions import situation_from
    from cell.station import OraclePerception

    world = station.world
    world.reset("top+side", seed=seed)
    shoes = world.snapshot().shoes
    top = next(i for i, s in enumerate(shoes) if s.state is ShoeState.TOP)
    side = 1 - top
    apart = 0.002 + (shoes[top].size.width + shoes[side].size.height) / 2
    for flank in (-1.0, 1.0):
        world.rest_shoe(top, 0.50, -0.12, 0.0, ShoeState.TOP)
        world.rest_shoe(side, 0.50, -0.12 + flank * apart, 0.0, ShoeState.SIDE, shoes[side].visible_side)
        a, b = world.footprints()
        assert gap(a[:, :2], b[:, :2]) < 0.005  # they touch
        if all(v.touching for v in situation_from(OraclePerception(world).perceive()).table):
            return
    raise AssertionError("no flank where the shoes are perceived touching")


def test_touching_shoes_are_parted_before_anything_else_and_the_pair_packed() -> None:
    """The whole loop: perceived touching, one shoe is lifted onto free table as it lay, then the pair is
    placed as usual. Oracle perception: touching from the first frame, the camera sees one blob (it parts
    two shoes only by where they lay in an earlier frame, perception.split; an instance detector is #15's)."""
    for seed in range(2):
        station = DirectStation.create("sports", "sports", seed=seed, perception="oracle")
        try:
            _touching_pair(station, seed)
            summary = pack_pair(station, load_tree("sports"), "top+side", seed, reset=False)
        finally:
            station.close()
        assert summary["success"], (seed, summary.get("failure"))
        skills = [s["skill"] for s in summary["steps"]]
        assert skills[0] == "separate" and skills.count("separate") == 1, skills
        assert skills[1:] == ["place_first", "contact_place"], skills


def test_an_emergency_stop_while_parting_touching_shoes_aborts_with_no_motion_after_it() -> None:
    from cell.faults import FaultInjector, parse_faults

    station = DirectStation.create("sports", "sports", seed=0)
    injector = FaultInjector(parse_faults(["estop@1"]), seed=0).attach(station)
    try:
        _touching_pair(station, 0)
        injector.begin_pair(0)
        summary = pack_pair(station, load_tree("sports"), "top+side", 0, reset=False)
    finally:
        station.close()
    assert [(f.name, f.skill) for f in injector.fired] == [("estop", "separate")]
    assert not summary["success"] and summary["steps"][0]["skill"] == "separate"
    assert summary["steps"][0]["result"] in ("canceled", "aborted", "execution_failure"), summary["steps"][0]
    assert len(summary["steps"]) <= 2  # nothing but the stopped skill (and no go-home after an e-stop)
    assert injector.motions.after(injector.stops[0][1]) == 0


def test_separate_sets_a_table_shoe_down_clear_of_its_partner_and_refuses_a_box_shoe(
        context: SceneContext, shoe_in_scene: Callable[..., ShoeInScene]) -> None:
    ctx, (top, side) = context(shoe_in_scene(ShoeState.TOP, None, x=0.50, y=-0.10, yaw=0.0),
                               shoe_in_scene(ShoeState.SIDE, VisibleSide.INSIDE, Handedness.RIGHT, x=0.50, y=-0.21,
                                             yaw=0.0))
    plan = plan_separate(ctx, side)
    assert plan.skill == "separate" and plan.expected_state is ShoeState.SIDE
    spot = np.array([plan.notes["spot_x"], plan.notes["spot_y"]])
    assert gap(footprint(side, spot), footprint(top)) >= DEFAULT_TAKE_OUT.ample_room
    # A retry (the first left them crowded) goes to the spot with the most room instead: farther off.
    from skills.retry import MissKind, Retry

    again = plan_separate(ctx, side, retry=Retry(1, MissKind.UNCHANGED))
    spot_again = np.array([again.notes["spot_x"], again.notes["spot_y"]])
    here = np.asarray(side.position, dtype=float)[:2]
    assert np.linalg.norm(spot_again - here) > np.linalg.norm(spot - here)
    in_box = replace(ctx, perception=replace(ctx.perception, shoes=(top,), shoes_in_box=(side,)))
    with pytest.raises(SkillPlanningError, match="this one is in the box") as err:
        plan_separate(in_box, side)
    assert err.value.status is SkillStatus.PRECONDITION_FAILURE
