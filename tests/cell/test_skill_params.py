"""A tree's speed_scale and grip_pressure reach the plans the station's skill backend makes and the gripper.

The in-process simulated station (its real StationSkills, SimArm and SimGripper): the first shoe of a
top+side pair is placed, then the top shoe's contact_place is planned and run. The tree file's values
arrive through :func:`cell.station.planner_params`, the one mapping from PackParams to the planners'.
"""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from behaviours import decisions
from behaviours.world_model import PackParams
from cell.station import DirectStation, planner_params
from domain.perceived import Perception
from domain.scene import ShoeState, VisibleSide
from skills.params import ContactPlaceParams, PickPlaceParams, SideRotation, ToppleParams
from skills.plan import GripperAction, MotionPlan
from skills.registry import SKILLS
from trees.loader import TreeFileError, load_tree


@pytest.fixture(scope="module")
def station() -> Iterator[DirectStation]:
    made = DirectStation.create("sports", "sports")
    yield made
    made.close()


def tree_params(**overrides: object) -> PackParams:
    return load_tree("sports", overrides=overrides or None).params


def step_for(perception: Perception, skill: str, state: ShoeState) -> decisions.Step:
    """The tree's step for the table shoe in ``state`` (indices as the tree's decisions give them)."""
    view = next(v for v in decisions.situation_from(perception).table if v.state is state)
    return decisions.Step(skill, view, VisibleSide.INSIDE if skill == decisions.PUSH else None)


def grasp(plan: MotionPlan) -> GripperAction:
    (action,) = (s for s in plan.steps if isinstance(s, GripperAction) and s.close)
    return action


def run(station: DirectStation, plan: MotionPlan) -> None:
    result = station.skills.start(plan).wait(60.0)
    assert result is not None and result.ok, result


def test_planner_params_gives_every_planner_the_trees_speed_and_the_grasps_its_pressure() -> None:
    params = tree_params(speed_scale=0.3, grip_pressure=0.6, contact_offset_m=0.02, side_topple="slender")
    given = planner_params(params)
    assert set(given) == set(SKILLS)
    assert {name: type(p) for name, p in given.items()} == {name: s.params_type for name, s in SKILLS.items()}
    assert {p.speed_scale for p in given.values()} == {0.3}
    grasped = {name: p.grip_pressure for name, p in given.items() if isinstance(p, PickPlaceParams)}
    assert grasped == {"place_first": 0.6, "place_second": 0.6, "contact_place": 0.6, "contact_place_first": 0.6,
                       "take_out": 0.6, "separate": 0.6}  # they grasp
    assert {n for n, s in SKILLS.items() if s.grasps} == set(grasped)
    contact = given["contact_place"]
    assert isinstance(contact, ContactPlaceParams) and contact.offset_m == 0.02
    side, top = given["topple_side"], given["topple_top"]
    assert isinstance(side, ToppleParams) and side.side_rotation is SideRotation.SLENDER
    assert isinstance(top, ToppleParams) and top.side_rotation is SideRotation.AUTO  # topple_top reads no side_topple


def test_push_plan_takes_longer_at_half_speed(station: DirectStation) -> None:
    station.skills.home()
    station.control.reset("bottom+bottom", 0)
    perception = station.perception.perceive()
    step = step_for(perception, decisions.PUSH, ShoeState.BOTTOM)
    slow, fast = (station.skills.plan(step, perception, tree_params(speed_scale=s)) for s in (0.5, 1.0))
    assert slow.skill == fast.skill == "push"
    assert slow.robot_time_s > fast.robot_time_s + 0.5, (slow.robot_time_s, fast.robot_time_s)


def test_contact_place_takes_longer_at_half_speed_and_grips_at_the_trees_pressure(station: DirectStation) -> None:
    station.skills.home()
    station.control.reset("top+side", 1)
    perception = station.perception.perceive()
    gripper = station.station.gripper
    sent = len(gripper.commands)
    params = tree_params(grip_pressure=0.4)
    first = station.skills.plan(step_for(perception, decisions.PLACE_FIRST, ShoeState.SIDE), perception, params)
    assert grasp(first).pressure == 0.4
    run(station, first)

    perception = station.perception.perceive()
    assert len(perception.shoes_in_box) == 1
    step = step_for(perception, decisions.CONTACT_PLACE, ShoeState.TOP)
    slow, fast = (station.skills.plan(step, perception, params.replace(speed_scale=s)) for s in (0.5, 1.0))
    assert slow.skill == fast.skill == "contact_place"
    assert slow.robot_time_s > fast.robot_time_s + 0.5, (slow.robot_time_s, fast.robot_time_s)
    assert grasp(fast).pressure == 0.4
    run(station, fast)
    # What the simulated gripper received: open, grasp at 0.4, release; for each of the two shoes.
    assert [(c.close, c.pressure) for c in gripper.commands[sent:]] == [(False, 1.0), (True, 0.4), (False, 1.0)] * 2


@pytest.mark.parametrize(("name", "value", "problem"), [
    ("grip_pressure", 0.0, "0.0 is outside 0.05..1.0"),
    ("grip_pressure", 1.2, "1.2 is outside 0.05..1.0"),
    ("speed_scale", 0.0, "0.0 is outside 0.01..1.0"),
    ("speed_scale", 2.0, "2.0 is outside 0.01..1.0"),
])
def test_a_tree_value_out_of_range_is_refused_by_name(name: str, value: float, problem: str) -> None:
    with pytest.raises(TreeFileError, match=f"override {name}: {problem}"):
        load_tree("sports", overrides={name: value})
