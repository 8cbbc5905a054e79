"""The pure decision core: combinations, placeability, paper toppling counts, step choices."""

from __future__ import annotations

import itertools
from dataclasses import replace
from typing import TYPE_CHECKING

import pytest

from behaviours import decisions as d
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
def test_every_situation_with_a_valid_box_reaches_packed_or_is_explained(
        contact: bool, pack_params: Callable[..., PackParams]) -> None:
    p = pack_params(use_contact=contact)
    for in_box in (0, 1, 2):
        for states in itertools.product(STATES, repeat=2):
            s = sit(*states[in_box:], box=tuple(states[:in_box]))
            path = d.plan_path(s, p)
            if d.box_valid(s) and len(s.box) < 2:
                assert path is not None and len(path) <= 5, (in_box, states)
            elif not d.is_packed(s):
                assert path is None and d.decide(s, p) is None
                assert "box holds" in d.explain(s, p)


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
    bottom = d.ShoeView(ShoeState.BOTTOM, None, False, 0, 0.1, (0.0, 0.0), outward)
    top = d.ShoeView(ShoeState.TOP, None, False, 1, 0.2, (0.0, 0.2), (1.0, 0.0))
    step = d.step_for(d.PUSH, d.Situation((bottom, top)), pack_params())
    assert step.want_visible is want
    topple = d.step_for(d.TOPPLE_TOP, d.Situation((replace(bottom, state=ShoeState.TOP), top)), pack_params())
    assert topple.want_visible is want


def test_a_partner_on_its_side_still_decides_the_side_whichever_way_that_rolls(
        pack_params: Callable[..., PackParams]) -> None:
    bottom = d.ShoeView(ShoeState.BOTTOM, None, False, 0, 0.1, (0.0, 0.0), (0.0, -1.0))
    side = d.ShoeView(ShoeState.SIDE, INSIDE, False, 1, 0.2, (0.0, 0.2), (1.0, 0.0))
    assert d.step_for(d.PUSH, d.Situation((bottom, side)), pack_params()).want_visible is OUTSIDE  # rolls towards it
