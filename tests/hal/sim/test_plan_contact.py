"""Shoes meet on the table: a shoe driven into another pushes it, a wall stops both, and the world applies it."""

from __future__ import annotations

import numpy as np
import pytest

from domain.catalogue import load_box, load_shoe
from domain.scene import ShoePose, ShoeState
from hal.sim.plan_contact import Footprint, PlanPose, shove
from hal.sim.world import CellWorld
from skills.take_out import gap

SHOE = np.array([[-0.14, -0.05], [0.14, -0.05], [0.14, 0.05], [-0.14, 0.05]])
"""A 28 x 10 cm footprint about its centre."""


def _at(x: float, y: float, yaw: float = 0.0) -> Footprint:
    return Footprint(SHOE, PlanPose(x, y, yaw))


def test_a_shoe_driven_into_another_pushes_it_clear_in_the_direction_of_travel() -> None:
    result = shove(_at(0.0, -0.05), PlanPose(0.0, -0.20, 0.0), [_at(0.0, 0.0)])
    (pushed,) = result.others
    assert pushed.dy >= 0.05 - 0.002  # at least out of the mover's way: the footprints no longer overlap
    assert abs(pushed.dx) < 0.005 and abs(pushed.dyaw) < 0.05
    assert pushed.dy < 0.15  # friction stops it within a few centimetres of sliding
    assert result.moving.distance < 0.002  # nothing held the mover back


def test_a_shoe_that_never_comes_near_leaves_the_other_where_it_was() -> None:
    result = shove(_at(0.5, 0.5), PlanPose(0.5, 0.3, 0.0), [_at(0.0, 0.0)])
    assert result.others[0].distance == 0.0 and result.moving.distance == 0.0


def test_a_shoe_pinned_against_a_wall_stops_the_one_that_pushes_it() -> None:
    wall = ((-1.0, 0.06), (1.0, 0.06))
    result = shove(_at(0.0, -0.05), PlanPose(0.0, -0.20, 0.0), [_at(0.0, 0.0)], [wall])
    (pushed,) = result.others
    assert 0.0 < pushed.dy < 0.012  # up to the wall (8 mm of room), not through it
    assert result.moving.dy < -0.03  # the mover stopped short of where it was driven


def test_an_off_centre_hit_turns_the_other_shoe() -> None:
    result = shove(_at(0.20, -0.03, 0.5), PlanPose(0.20, -0.25, 0.5), [_at(0.0, 0.0)])
    assert result.others[0].distance > 0.01 and abs(result.others[0].dyaw) > 0.02


def test_footprints_are_convex_outlines_about_their_centre_and_refuse_too_few_points() -> None:
    points = np.array([[1.0, 1.0], [1.28, 1.0], [1.28, 1.1], [1.0, 1.1], [1.1, 1.05]])  # one inside
    footprint = Footprint.of_points(points, 0.0)
    assert (footprint.pose.x, footprint.pose.y) == pytest.approx((1.14, 1.05))
    assert len(footprint.outline) == 4
    np.testing.assert_allclose(np.sort(footprint.corners(), axis=0), np.sort(points[:4], axis=0), atol=1e-9)
    with pytest.raises(ValueError, match="at least 3 distinct points"):
        Footprint.of_points(np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 1.0]]), 0.0)


def _footprint_rect(world: CellWorld, index: int) -> np.ndarray:
    return world._plan_footprint(world._shoes[index]).corners()


def test_in_the_world_a_shoe_dropped_onto_its_partner_pushes_it_and_they_never_overlap() -> None:
    """A released shoe that would land across the other one: the other is shoved aside by physics, and the
    two footprints end apart (within the contact slop), the event recorded."""
    model = load_shoe("sports")
    world = CellWorld(model, load_box(model.default_box), seed=3)
    world.reset("top+top")
    lying = world.snapshot().shoes[0]
    x, y = lying.pose.position[:2]
    # Hold the other shoe 3 cm beside the first, then let it go: it lands overlapping the first one.
    world.place_shoe(1, ShoePose.on_table(x, y + 0.03, 0.0, ShoeState.TOP, None, world.snapshot().shoes[1].handedness,
                                          z=0.05))
    other = world._shoes[1]
    world._held, other.held = 1, True
    world._grip = np.eye(4)
    world._release()
    assert any(e["event"] == "shoved" and e["shoe"] == world._shoes[0].name for e in world.events)
    a, b = _footprint_rect(world, 0), _footprint_rect(world, 1)
    assert gap(a, b) > -0.004, gap(a, b)


def test_a_shoe_over_the_box_is_not_shoved_through_its_walls() -> None:
    """A shoe in the box that pokes above the rim (so not "in the box") is the walls' to hold: a shoe that
    lands beside the box across it pushes nothing (the plan-view contact knows only the walls' outsides)."""
    model = load_shoe("sports")
    world = CellWorld(model, load_box(model.default_box), seed=3)
    world.reset("top+top")
    c = np.asarray(world.box.center, dtype=float)
    hand = world.snapshot().shoes[0].handedness
    world.place_shoe(0, ShoePose.on_table(c[0], c[1], 0.0, ShoeState.TOP, None, hand, z=0.05), in_box=False)
    assert world._over_box(world._shoes[0]) and not world._shoes[0].in_box
    held = world.snapshot().shoes[1].handedness
    world.place_shoe(1, ShoePose.on_table(c[0], c[1] - 0.2, 0.0, ShoeState.TOP, None, held))
    assert not world._over_box(world._shoes[1])
    before = world._shoes[0].position.copy()
    world._shove_others(1, (np.array([c[0], c[1], 0.05]), np.eye(3)))  # it came from right across the first
    np.testing.assert_allclose(world._shoes[0].position, before)
    assert not any(e["event"] == "shoved" for e in world.events)
