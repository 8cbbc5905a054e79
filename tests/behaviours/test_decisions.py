"""The pure decision core: combinations, placeability, paper toppling counts, step choices."""

from __future__ import annotations

import itertools
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np
import pytest

from behaviours import decisions as d
from behaviours import room
from domain.perceived import Perception
from domain.scene import COMBINATIONS, ShoeState, VisibleSide

if TYPE_CHECKING:
    from collections.abc import Callable

    from behaviours.world_model import PackParams

    ComboStates = dict[str, tuple[tuple[ShoeState, VisibleSide | None], ...]]

INSIDE, OUTSIDE = VisibleSide.INSIDE, VisibleSide.OUTSIDE


def sit(*table: tuple[ShoeState, VisibleSide | None], box: tuple[tuple[ShoeState, VisibleSide | None], ...] = ()):
    return d.Situation(tuple(d.ShoeView(s, v, False, i, 0.1 * (i + 1)) for i, (s, v) in enumerate(table)),
                       tuple(d.ShoeView(s, v, True, i) for i, (s, v) in enumerate(box)))


@pytest.mark.parametrize("combo", COMBINATIONS)
def test_combination_names(combo: str, combo_states: ComboStates) -> None:
    assert d.combination(sit(*combo_states[combo])) == combo
    assert d.combination(sit(*reversed(combo_states[combo]))) == combo


@pytest.mark.parametrize("contact", [True, False])
def test_toppling_counts_are_the_papers(contact: bool, paper_topples_contact: dict[str, int],
                                        paper_topples_no_contact: dict[str, int],
                                        pack_params: Callable[..., PackParams], combo_states: ComboStates) -> None:
    table = paper_topples_contact if contact else paper_topples_no_contact
    p = pack_params(use_contact=contact)
    counts = {c: d.toppling_count(sit(*combo_states[c]), p) for c in COMBINATIONS}
    assert counts == table
    assert sum(counts.values()) == (6 if contact else 10)


def test_placeable_pairs(pack_params: Callable[..., PackParams]) -> None:
    assert d.is_placeable(sit((ShoeState.SIDE, INSIDE), (ShoeState.SIDE, OUTSIDE)), pack_params())
    assert not d.is_placeable(sit((ShoeState.SIDE, INSIDE), (ShoeState.SIDE, INSIDE)), pack_params())
    assert d.is_placeable(sit((ShoeState.TOP, None), (ShoeState.SIDE, INSIDE)), pack_params())
    assert not d.is_placeable(sit((ShoeState.TOP, None), (ShoeState.SIDE, INSIDE)), pack_params(use_contact=False))
    assert not d.is_placeable(sit((ShoeState.TOP, None), (ShoeState.TOP, None)), pack_params())


def test_push_direction_pairs_with_the_side_shoe(pack_params: Callable[..., PackParams]) -> None:
    for visible in (INSIDE, OUTSIDE):
        step = d.decide(sit((ShoeState.SIDE, visible), (ShoeState.BOTTOM, None)), pack_params())
        assert step is not None and step.skill == d.PUSH and step.want_visible is visible.opposite()


def test_bottom_bottom_pushes_in_opposite_directions(pack_params: Callable[..., PackParams]) -> None:
    p = pack_params()
    path = d.plan_path(sit((ShoeState.BOTTOM, None), (ShoeState.BOTTOM, None)), p)
    assert path is not None
    pushes = [s for s in path if s.skill == d.PUSH]
    assert len(pushes) == 2 and pushes[0].want_visible is not pushes[1].want_visible


def test_side_shoe_goes_first_and_second_pairs_with_it(pack_params: Callable[..., PackParams]) -> None:
    p = pack_params()
    path = d.plan_path(sit((ShoeState.TOP, None), (ShoeState.SIDE, INSIDE)), p)
    assert [s.skill for s in path or []] == [d.PLACE_FIRST, d.CONTACT_PLACE]
    assert path is not None and path[0].shoe is not None and path[0].shoe.state is ShoeState.SIDE


def test_reorient_choice_picks_nearest_or_farthest(pack_params: Callable[..., PackParams]) -> None:
    s = sit((ShoeState.TOP, None), (ShoeState.TOP, None))
    near = d.decide(s, pack_params())
    far = d.decide(s, pack_params(reorient_shoe="farthest_box"))
    assert near is not None and far is not None and near.shoe is not None and far.shoe is not None
    assert (near.shoe.index, far.shoe.index) == (0, 1)


def test_with_one_in_the_box_the_table_shoe_completes_the_pair(pack_params: Callable[..., PackParams]) -> None:
    p = pack_params(use_contact=False)
    step = d.decide(sit((ShoeState.TOP, None), box=((ShoeState.SIDE, INSIDE),)), p)
    assert step is not None and (step.skill, step.want_visible) == (d.TOPPLE_TOP, OUTSIDE)
    step = d.decide(sit((ShoeState.SIDE, INSIDE), box=((ShoeState.SIDE, INSIDE),)), p)
    assert step is not None and step.skill == d.TOPPLE_SIDE


STATES = [(ShoeState.TOP, None), (ShoeState.SIDE, INSIDE), (ShoeState.SIDE, OUTSIDE), (ShoeState.BOTTOM, None)]


@pytest.mark.parametrize("contact", [True, False])
def test_every_situation_reaches_packed_taking_a_misplaced_shoe_out_first(
        contact: bool, pack_params: Callable[..., PackParams]) -> None:
    p = pack_params(use_contact=contact)
    for in_box in (0, 1, 2):
        for states in itertools.product(STATES, repeat=2):
            s = sit(*states[in_box:], box=tuple(states[:in_box]))
            path = d.plan_path(s, p)
            assert path is not None, (in_box, states)
            if d.is_packed(s):
                assert path == []
            elif d.box_valid(s):
                assert 1 <= len(path) <= 5 and d.TAKE_OUT not in [step.skill for step in path], (in_box, states)
            else:  # at most two shoes out (both misplaced), then the pair from the table
                takes = [step.skill for step in path].count(d.TAKE_OUT)
                assert path[0].skill == d.TAKE_OUT and 1 <= takes <= 2 and len(path) <= 6, (in_box, states)
                assert "box holds" in d.explain(s, p)  # what a tree without take_out reports


def test_take_out_leaves_the_first_shoe_where_it_belongs(pack_params: Callable[..., PackParams]) -> None:
    """Of two side shoes showing the same side, the one farther from P_B (the second placed) comes out;
    a shoe not on its side comes out before any side shoe."""
    first = d.ShoeView(ShoeState.SIDE, INSIDE, in_box=True, index=0, from_first_spot=0.07)
    second = d.ShoeView(ShoeState.SIDE, INSIDE, in_box=True, index=1, from_first_spot=0.15)
    step = d.decide(d.Situation(box=(first, second)), pack_params())
    assert step is not None and step.skill == d.TAKE_OUT and step.shoe is second
    upright = d.ShoeView(ShoeState.TOP, None, in_box=True, index=1, from_first_spot=0.02)
    step = d.decide(d.Situation(box=(first, upright)), pack_params())
    assert step is not None and step.shoe is upright
    after = d.ideal_outcome(d.Situation(box=(first, upright)), step)
    assert after.box == (first,) and [s.state for s in after.table] == [ShoeState.TOP]
    assert not any(s.in_box for s in after.table)


def test_step_for_refuses_a_skill_that_does_not_apply(pack_params: Callable[..., PackParams]) -> None:
    with pytest.raises(d.NoStep):
        d.step_for(d.PUSH, sit((ShoeState.TOP, None), (ShoeState.SIDE, INSIDE)), pack_params())
    with pytest.raises(d.NoStep):
        d.step_for(d.PLACE_SECOND, sit((ShoeState.TOP, None), (ShoeState.SIDE, INSIDE)), pack_params())


def test_a_shoe_the_planner_refused_is_tried_last(pack_params: Callable[..., PackParams]) -> None:
    near = d.ShoeView(ShoeState.SIDE, VisibleSide.INSIDE, index=0, box_distance=0.2, xy=(0.77, -0.15))
    far = d.ShoeView(ShoeState.SIDE, VisibleSide.INSIDE, index=1, box_distance=0.4, xy=(0.45, -0.30))
    sit = d.Situation(table=(near, far))
    assert d.step_for(d.TOPPLE_SIDE, sit, pack_params()).shoe is near
    # Re-perceived a few millimetres away, the refused shoe still counts as the one refused.
    assert d.step_for(d.TOPPLE_SIDE, sit, pack_params(), refused=((0.765, -0.148),)).shoe is far
    # When every candidate was refused, the preference order stands.
    assert d.step_for(d.TOPPLE_SIDE, sit, pack_params(), refused=((0.77, -0.15), (0.45, -0.30))).shoe is near


@pytest.mark.parametrize(("outward", "want"), [((0.0, 1.0), OUTSIDE), ((0.0, -1.0), INSIDE), ((1.0, 0.0), OUTSIDE)])
def test_a_free_push_rolls_the_shoe_away_from_its_partner(
        outward: tuple[float, float], want: VisibleSide, pack_params: Callable[..., PackParams]) -> None:
    """The partner lies at +y. Leaving OUTSIDE up lands the inside face: the shoe rolls along -outward.
    Rolling across the line to the partner (outward along x) either way will do: the preferred side."""
    bottom = d.ShoeView(ShoeState.BOTTOM, None, False, 0, 0.1, (0.49, -0.2), outward)
    top = d.ShoeView(ShoeState.TOP, None, False, 1, 0.2, (0.49, 0.0), (1.0, 0.0))
    step = d.step_for(d.PUSH, d.Situation((bottom, top)), pack_params())
    assert step.want_visible is want
    topple = d.step_for(d.TOPPLE_TOP, d.Situation((replace(bottom, state=ShoeState.TOP), top)), pack_params())
    assert topple.want_visible is want


def _box_at(x: float, y: float) -> room.BoxFootprint:
    return room.BoxFootprint((x, y), (1.0, 0.0), (0.17, 0.12))


@pytest.mark.parametrize(("outward", "want"), [((0.0, 1.0), OUTSIDE), ((0.0, -1.0), INSIDE)])
def test_a_free_push_does_not_roll_the_shoe_against_the_box(
        outward: tuple[float, float], want: VisibleSide, pack_params: Callable[..., PackParams]) -> None:
    """The box stands 8 cm beyond the shoe's flank at +y: rolled that way the shoe would lean on it (the box's
    outline breaks to the camera), so it rolls the other way, though its partner (far off at -x) allows either."""
    bottom = d.ShoeView(ShoeState.BOTTOM, None, False, 0, 0.1, (0.49, -0.2), outward)
    top = d.ShoeView(ShoeState.TOP, None, False, 1, 0.3, (0.20, -0.2), (1.0, 0.0))
    sit = d.Situation((bottom, top), box_footprint=_box_at(0.49, 0.0))
    assert sit.box_footprint is not None and sit.box_footprint.distance(np.array([0.49, -0.2])) == pytest.approx(0.08)
    assert d.step_for(d.PUSH, sit, pack_params()).want_visible is want
    assert d.step_for(d.PUSH, d.Situation((bottom, top)), pack_params()).want_visible is OUTSIDE  # no box: preferred


def test_a_free_topple_does_not_roll_the_shoe_out_of_the_shoe_area(pack_params: Callable[..., PackParams]) -> None:
    """At the area's -y edge, rolled further out the shoe leaves the camera's view: it rolls inwards, even
    towards its partner when that one lies far enough off."""
    edge = d.ShoeView(ShoeState.TOP, None, False, 0, 0.3, (0.49, -0.31), (0.0, -1.0))
    partner = d.ShoeView(ShoeState.TOP, None, False, 1, 0.3, (0.49, 0.0), (1.0, 0.0))
    # Leaving OUTSIDE up rolls along -outward (+y, inwards, towards the partner 31 cm off).
    assert d.step_for(d.TOPPLE_TOP, d.Situation((edge, partner)), pack_params()).want_visible is OUTSIDE
    assert d.step_for(d.TOPPLE_TOP, d.Situation((replace(edge, outward=(0.0, 1.0)), partner)),
                      pack_params()).want_visible is INSIDE


def test_box_footprint_distance_is_signed() -> None:
    box = _box_at(0.5, 0.1)
    assert box.distance(np.array([0.5, 0.1])) == pytest.approx(-0.12)  # the centre: the nearer long wall 12 cm off
    assert box.distance(np.array([0.5 + 0.17 + 0.03, 0.1 + 0.12 + 0.04])) == pytest.approx(0.05)  # off a corner


def test_a_partner_on_its_side_still_decides_the_side_whichever_way_that_rolls(
        pack_params: Callable[..., PackParams]) -> None:
    bottom = d.ShoeView(ShoeState.BOTTOM, None, False, 0, 0.1, (0.0, 0.0), (0.0, -1.0))
    side = d.ShoeView(ShoeState.SIDE, INSIDE, False, 1, 0.2, (0.0, 0.2), (1.0, 0.0))
    assert d.step_for(d.PUSH, d.Situation((bottom, side)), pack_params()).want_visible is OUTSIDE  # rolls towards it


def test_a_retry_takes_the_other_shoe_when_either_would_do_and_says_which_retry_it_is(
        pack_params: Callable[..., PackParams]) -> None:
    from behaviours.world_model import Miss
    from skills.retry import MissKind, Retry

    near = d.ShoeView(ShoeState.TOP, index=0, box_distance=0.2, xy=(0.60, -0.10))
    far = d.ShoeView(ShoeState.TOP, index=1, box_distance=0.4, xy=(0.40, -0.30))
    both_top = d.Situation(table=(near, far))
    first = d.step_for(d.TOPPLE_TOP, both_top, pack_params())
    assert first.shoe is near and first.retry is None
    missed = (Miss(d.TOPPLE_TOP, (0.605, -0.098), MissKind.UNCHANGED),)
    again = d.step_for(d.TOPPLE_TOP, both_top, pack_params(), misses=missed)
    assert again.shoe is far and again.retry == Retry(1, MissKind.UNCHANGED)
    other_skill = (Miss(d.PUSH, (0.605, -0.098), MissKind.UNCHANGED),)
    assert d.step_for(d.TOPPLE_TOP, both_top, pack_params(), misses=other_skill) == first


def test_a_free_side_turns_the_other_way_after_two_tries_that_left_the_shoe_as_it_was(
        pack_params: Callable[..., PackParams]) -> None:
    from behaviours.world_model import Miss
    from skills.retry import MissKind

    bottom = d.ShoeView(ShoeState.BOTTOM, index=0, xy=(0.5, -0.2))
    top = d.ShoeView(ShoeState.TOP, index=1, xy=(0.4, 0.0))
    sit = d.Situation(table=(bottom, top))
    free = d.step_for(d.PUSH, sit, pack_params()).want_visible
    once = (Miss(d.PUSH, bottom.xy, MissKind.UNCHANGED),)
    assert d.step_for(d.PUSH, sit, pack_params(), misses=once).want_visible is free
    twice = once * 2
    turned = d.step_for(d.PUSH, sit, pack_params(), misses=twice)
    assert free is not None and turned.want_visible is free.opposite() and turned.retry is not None
    # with its partner on its side the side is the pair's, whatever the misses
    side = d.ShoeView(ShoeState.SIDE, INSIDE, index=1, xy=(0.4, 0.0))
    forced = d.Situation(table=(bottom, side))
    assert d.step_for(d.PUSH, forced, pack_params(), misses=twice).want_visible is OUTSIDE


def test_a_miss_is_judged_by_the_shoe_found_where_the_step_acted(pack_params: Callable[..., PackParams]) -> None:
    from behaviours.world_model import PendingStep
    from skills.retry import MissKind

    pending = PendingStep("push(bottom->inside)", 3, d.PUSH, (0.5, -0.2), "bottom")
    still = d.Situation(table=(d.ShoeView(ShoeState.BOTTOM, xy=(0.51, -0.2)),))
    assert d.miss_kind(still, pending) is MissKind.UNCHANGED
    wrong_face = d.Situation(table=(d.ShoeView(ShoeState.SIDE, OUTSIDE, xy=(0.52, -0.17)),))
    assert d.miss_kind(wrong_face, pending) is MissKind.OVERDONE
    rolled_away = d.Situation(table=(d.ShoeView(ShoeState.BOTTOM, xy=(0.7, -0.2)),))
    assert d.miss_kind(rolled_away, pending) is MissKind.OVERDONE


def test_a_lone_shoe_lying_the_second_shoes_way_round_is_taken_out(pack_params: Callable[..., PackParams]) -> None:
    """Its sole to wall C (a contact drop that knocked the first shoe out and stayed in): no second shoe can
    be placed beside it, so the box is no valid first shoe and the shoe comes out."""
    wrong_way = d.ShoeView(ShoeState.SIDE, OUTSIDE, in_box=True, sole_to_c=True)
    table = d.ShoeView(ShoeState.SIDE, INSIDE, index=0, xy=(0.5, -0.2))
    sit = d.Situation(table=(table,), box=(wrong_way,))
    assert not d.box_valid(sit) and d.misplaced_in_box(sit) is wrong_way
    step = d.decide(sit, pack_params())
    assert step is not None and step.skill == d.TAKE_OUT
    right_way = replace(wrong_way, sole_to_c=False)
    assert d.box_valid(d.Situation(table=(table,), box=(right_way,)))
    packed = d.Situation(box=(replace(table, in_box=True), wrong_way))  # the second shoe lies so: packed
    assert d.is_packed(packed) and d.misplaced_in_box(packed) is None


def test_a_box_shoe_with_its_sole_to_wall_c_is_seen_so_from_its_keypoints() -> None:
    from domain.scene import BoxPlacement, Handedness, SceneSnapshot, ShoeInScene, ShoePose, ShoeSize
    from perception.oracle import oracle_perception

    box = BoxPlacement((0.55, 0.27, 0.0), 0.0, (0.30, 0.22, 0.11))
    size = ShoeSize(0.281, 0.10, 0.11)

    def boxed(visible: VisibleSide, yaw: float) -> ShoeInScene:
        pose = ShoePose.on_table(0.55, 0.27, yaw, ShoeState.SIDE, visible, Handedness.LEFT, z=size.width / 2)
        return ShoeInScene("left", Handedness.LEFT, "sports", size, pose, ShoeState.SIDE, visible, in_box=True)

    ways = set()
    for visible in (INSIDE, OUTSIDE):
        for yaw in (0.0, np.pi):
            perception = oracle_perception(SceneSnapshot(0.0, box, "sports", (boxed(visible, yaw),)))
            (view,) = d.situation_from(perception).box
            ways.add(view.sole_to_c)
    assert ways == {True, False}  # half the ways a side shoe can lie put its sole to wall C


def _pair_at(y_apart: float) -> Perception:
    from tests.fakes import perceived

    return Perception(shoes=(perceived(ShoeState.TOP, None, 0.45, -0.05),
                             perceived(ShoeState.SIDE, INSIDE, 0.50, -0.05 - y_apart)))


def test_table_shoes_whose_footprints_come_within_a_centimetre_touch_and_are_parted_first(
        pack_params: Callable[..., PackParams]) -> None:
    """Side by side (10 cm wide each): 5 mm of table between them is touching, 2 cm is not. Touching, the
    pair is parted before any other step, even a placeable one (top+side with contact)."""
    touching = d.situation_from(_pair_at(0.105))
    apart = d.situation_from(_pair_at(0.12))
    assert all(s.touching for s in touching.table) and not any(s.touching for s in apart.table)
    assert d.PREDICATES["needs_room"](touching, pack_params())
    assert d.decide(apart, pack_params()) is not None and d.decide(apart, pack_params()).skill == d.PLACE_FIRST
    step = d.decide(touching, pack_params())
    assert step is not None and step.skill == d.SEPARATE and step.shoe is not None and step.shoe.touching
    # Room to work is the separation's goal, not a step of the progress measure: a push that left the shoes
    # touching still did what it was for.
    assert d.remaining_steps(touching, pack_params()) == d.remaining_steps(apart, pack_params())
    path = d.plan_path(touching, pack_params())
    assert path is not None and path[0].skill == d.SEPARATE and d.crowded(touching) and not d.crowded(apart)


def test_a_shoe_seen_alone_or_with_a_footprint_that_is_not_finite_touches_nothing() -> None:
    from tests.fakes import perceived

    lone = d.situation_from(Perception(shoes=(perceived(ShoeState.TOP, None, 0.45, -0.05),)))
    assert not lone.table[0].touching
    nan = replace(perceived(ShoeState.TOP, None, 0.45, -0.15), yaw=float("nan"))
    assert not d.situation_from(Perception(shoes=(perceived(ShoeState.TOP, None, 0.45, -0.05), nan))).table[0].touching


def test_a_shoe_whose_forced_roll_would_land_on_its_partner_is_moved_to_room_first(
        pack_params: Callable[..., PackParams]) -> None:
    """side+bottom: the sole-up shoe must end showing the side opposite its partner's, which fixes its roll. Here
    that roll runs towards the partner 15 cm off: it would land on it, so it is set down elsewhere first; the
    other face pointing there, the roll runs away and nothing moves first."""
    from tests.fakes import perceived

    def pair(outward_y: float, state: ShoeState = ShoeState.BOTTOM) -> d.Situation:
        bottom = replace(perceived(state, None, 0.45, -0.05), keypoints=_flanks(0.45, -0.05, outward_y))
        partner = perceived(ShoeState.SIDE, INSIDE, 0.45, -0.20)
        return d.situation_from(Perception(shoes=(bottom, partner)))

    # The partner shows its inside, so the sole-up shoe must end outside up: it rolls along -outward.
    towards = pair(outward_y=1.0)  # -outward points at the partner (-y)
    assert [s.roll_blocked for s in towards.table] == [True, False] and not any(s.touching for s in towards.table)
    step = d.decide(towards, pack_params())
    assert step is not None and step.skill == d.SEPARATE and step.shoe is towards.table[0]
    away = pair(outward_y=-1.0)
    assert not any(s.crowded for s in away.table)
    assert d.decide(away, pack_params()).skill == d.PUSH  # type: ignore[union-attr]
    assert d.remaining_steps(towards, pack_params()) == d.remaining_steps(away, pack_params())
    # A top shoe there is placed by contact as it lies: no roll, nothing to move.
    assert not any(s.crowded for s in pair(outward_y=1.0, state=ShoeState.TOP).table)


def _flanks(x: float, y: float, outward_y: float) -> np.ndarray:
    """Keypoints of a shoe along +x at (x, y) whose outside keypoint lies ``outward_y`` (+-1) of its inside one."""
    kp = np.zeros((5, 3))
    kp[:, 0], kp[:, 1] = x, y
    kp[0, 0], kp[1, 0] = x + 0.14, x - 0.14  # toe, heel
    kp[3, 1], kp[4, 1] = y + 0.04 * outward_y, y - 0.04 * outward_y  # outside, inside
    return kp


def test_two_box_shoes_with_one_heading_are_no_packed_pair() -> None:
    """Inside+outside is not enough: a packed pair lies head to toe. Two shoes read with one heading (a blob
    split in two that was not the pair) are not confirmed; the one farther from P_B comes out."""
    first = d.ShoeView(ShoeState.SIDE, OUTSIDE, True, 0, from_first_spot=0.05, heading=(1.0, 0.0))
    second = d.ShoeView(ShoeState.SIDE, INSIDE, True, 1, from_first_spot=0.12, heading=(-1.0, 0.0))
    assert d.is_packed(d.Situation(box=(first, second)))
    assert d.is_packed(d.Situation(box=(first, replace(second, heading=None))))  # unknown: the sides decide
    parallel = d.Situation(box=(first, replace(second, heading=(0.98, 0.2))))
    assert not d.is_packed(parallel) and d.misplaced_in_box(parallel) is parallel.box[1]
