"""The shipped trees pack every combination in a scripted world, and recover from scripted faults."""

from __future__ import annotations

import itertools
from pathlib import Path
from typing import TYPE_CHECKING, Any

import py_trees
import pytest

from behaviours import decisions
from domain.perceived import Perception
from domain.scene import COMBINATIONS, ShoeState, VisibleSide
from tests.waiting import wait_until
from trees.builder import build_tree
from trees.loader import available_trees, load_tree

if TYPE_CHECKING:
    from collections.abc import Callable

    from behaviours.world_model import PackProgress
    from domain.perceived import PerceivedShoe
    from tests.fakes import FakeSkills, FakeWorld, Shoe, StaticSource

    RunTree = Callable[..., tuple[py_trees.behaviour.Behaviour, PackProgress, FakeSkills]]

Status = py_trees.common.Status
COMBOS = COMBINATIONS  # every combination the paper's toppling tables count
TREES = Path(__file__).resolve().parents[2] / "trees" / "data"


@pytest.fixture
def run(fake_skills: type[FakeSkills], install: Callable[..., PackProgress],
        tick_until_done: Callable[..., int]) -> RunTree:
    """``run(world, tree="sports", skills=None, **changes)``: tick the tree on the fakes until it ends."""

    def run_tree(world: FakeWorld, tree: str = "sports", skills: FakeSkills | None = None, **changes: object):
        spec = load_tree(tree, overrides=changes)
        skills = skills or fake_skills(world)
        progress = install(world, skills, **{k: v for k, v in spec.params.to_json().items()})
        root = build_tree(spec)
        tick_until_done(root)
        return root, progress, skills

    return run_tree


@pytest.mark.parametrize("combo", COMBOS)
@pytest.mark.parametrize("contact", [True, False])
def test_each_combination_packs_with_the_papers_toppling_count(
        combo: str, contact: bool, run: RunTree, fake_world: type[FakeWorld], paper_topples_contact: dict[str, int],
        paper_topples_no_contact: dict[str, int]) -> None:
    world = fake_world.of(combo)
    root, progress, _ = run(world, use_contact=contact)
    assert root.status == Status.SUCCESS, progress.failure
    assert world.packed
    assert progress.retries == 0
    expected = (paper_topples_contact if contact else paper_topples_no_contact)[combo]
    assert progress.toppling_count == expected
    skills = [s.skill for s in progress.steps]
    assert skills.count(decisions.CONTACT_PLACE) == (1 if contact and combo != "side+side-io" and
                                                     combo not in ("side+bottom", "bottom+bottom") else 0)
    assert skills[-2:][0] == decisions.PLACE_FIRST
    assert all(s.result == "success" for s in progress.steps)


def test_paper_totals(run: RunTree, fake_world: type[FakeWorld]) -> None:
    totals = []
    for contact in (True, False):
        total = 0
        for combo in COMBOS:
            world = fake_world.of(combo)
            _, progress, _ = run(world, use_contact=contact)
            total += progress.toppling_count
        totals.append(total)
    assert totals == [6, 10]


@pytest.mark.parametrize("tree", available_trees())
def test_every_shipped_tree_packs_top_bottom_and_same_sides(
        tree: str, run: RunTree, fake_world: type[FakeWorld]) -> None:
    for combo in ("top+bottom", "side+side-same"):
        world = fake_world.of(combo)
        root, progress, _ = run(world, tree=tree)
        assert root.status == Status.SUCCESS and world.packed, progress.failure


def over_rotate(world: FakeWorld, shoe: Shoe, step: decisions.Step) -> None:
    """A side->top topple that rolls on over the top onto the other side (the high heel's failure)."""
    shoe.state, shoe.visible = ShoeState.SIDE, shoe.visible.opposite() if shoe.visible else None


def no_effect(world: FakeWorld, shoe: Shoe, step: decisions.Step) -> None:
    pass


def dropped_on_table(world: FakeWorld, shoe: Shoe, step: decisions.Step) -> None:
    shoe.x, shoe.y = 0.5, 0.15  # fell from the fingers on the way, same state


def contact_lands_on_table_top(world: FakeWorld, shoe: Shoe, step: decisions.Step) -> None:
    shoe.state, shoe.visible, shoe.x = ShoeState.TOP, None, 0.55


def contact_lands_bottom_in_box(world: FakeWorld, shoe: Shoe, step: decisions.Step) -> None:
    shoe.state, shoe.visible, shoe.in_box = ShoeState.BOTTOM, None, True


def test_over_rotated_topple_that_gives_inside_outside_is_no_retry(run: RunTree, fake_world: type[FakeWorld]) -> None:
    world = fake_world.of("side+side-same", faults={0: over_rotate})
    root, progress, _ = run(world, tree="high_heel")
    assert root.status == Status.SUCCESS and world.packed
    assert progress.retries == 0 and progress.toppling_count == 1
    assert [s.skill for s in progress.steps] == ["topple_side", "place_first", "place_second"]


def test_topple_without_effect_is_retried_and_counted(run: RunTree, fake_world: type[FakeWorld]) -> None:
    world = fake_world.of("top+top", faults={0: no_effect})
    root, progress, _ = run(world)
    assert root.status == Status.SUCCESS and world.packed
    assert progress.retries == 1 and progress.toppling_count == 2


def test_a_topple_without_effect_is_retried_on_the_other_shoe_then_harder(
        run: RunTree, fake_world: type[FakeWorld]) -> None:
    """top+top without the contact method: either shoe will do, so the retry takes the other one; the third
    try is the second retry, planned harder (skills.retry) because the last one left its shoe as it was."""
    from skills.retry import MissKind, Retry

    world = fake_world.of("top+top", faults={0: no_effect, 1: no_effect})
    root, progress, skills = run(world, use_contact=False)
    assert root.status == Status.SUCCESS and world.packed, progress.failure
    topples = [s for s in skills.planned if s.skill == decisions.TOPPLE_TOP]
    assert len(topples) >= 3 and topples[0].shoe is not None and topples[1].shoe is not None
    assert topples[0].shoe.xy != topples[1].shoe.xy  # the other shoe
    assert [t.retry for t in topples[:3]] == [None, Retry(1, MissKind.UNCHANGED), Retry(2, MissKind.UNCHANGED)]
    assert progress.fallbacks == []


def test_top_shoes_that_will_not_topple_go_in_by_two_contact_drops(
        run: RunTree, fake_world: type[FakeWorld]) -> None:
    """top+top with the contact method: after two failed topples (one per shoe) a top shoe goes first into the
    box by a drop over wall B, the other by the usual drop over wall C; no third topple."""
    world = fake_world.of("top+top", faults={0: no_effect, 1: no_effect})
    root, progress, skills = run(world)
    assert root.status == Status.SUCCESS and world.packed, progress.failure
    assert [s.skill for s in progress.steps] == ["topple_top", "topple_top", "contact_place_first", "contact_place"]
    assert len(progress.fallbacks) == 1 and "contact drop over wall B" in progress.fallbacks[0]
    first = next(s for s in skills.planned if s.skill == decisions.CONTACT_PLACE_FIRST)
    assert first.want_visible is VisibleSide.OUTSIDE  # the tree's preferred side: either pairs


def test_the_open_loop_does_not_fall_back_to_a_first_contact_drop(
        run: RunTree, fake_world: type[FakeWorld]) -> None:
    world = fake_world.of("top+top", faults={0: no_effect, 1: no_effect})
    root, progress, _ = run(world, max_retries_per_step=0)
    assert root.status == Status.FAILURE and not world.packed
    assert [s.skill for s in progress.steps] == ["topple_top", "go_home"] and progress.fallbacks == []


def test_a_push_that_twice_leaves_the_shoe_sole_up_tries_the_other_face(
        run: RunTree, fake_world: type[FakeWorld]) -> None:
    world = fake_world.of("top+bottom", faults={0: no_effect, 1: no_effect})
    root, progress, skills = run(world)
    assert root.status == Status.SUCCESS and world.packed, progress.failure
    pushes = [s for s in skills.planned if s.skill == decisions.PUSH]
    assert len(pushes) == 3
    assert pushes[0].want_visible is pushes[1].want_visible
    assert pushes[2].want_visible is not None and pushes[2].want_visible is pushes[0].want_visible.opposite()
    assert [m.kind for m in progress.misses] == ["unchanged", "unchanged"]


def test_first_shoe_dropped_on_the_table_is_picked_again(run: RunTree, fake_world: type[FakeWorld]) -> None:
    world = fake_world.of("top+side", faults={0: dropped_on_table})
    root, progress, _ = run(world)
    assert root.status == Status.SUCCESS and world.packed
    assert [s.skill for s in progress.steps] == ["place_first", "place_first", "contact_place"]
    assert progress.retries == 1


def test_contact_drop_that_falls_back_on_the_table_is_tried_again(run: RunTree, fake_world: type[FakeWorld]) -> None:
    world = fake_world.of("top+side", faults={1: contact_lands_on_table_top})
    root, progress, _ = run(world)
    assert root.status == Status.SUCCESS and world.packed
    assert [s.skill for s in progress.steps][-2:] == ["contact_place", "contact_place"]


def contact_lands_same_side_in_box(world: FakeWorld, shoe: Shoe, step: decisions.Step) -> None:
    shoe.state, shoe.visible, shoe.in_box = ShoeState.SIDE, world.box_order[0].visible, True


def test_contact_drop_landing_bottom_in_the_box_is_taken_out_and_packed(
        run: RunTree, fake_world: type[FakeWorld]) -> None:
    world = fake_world.of("top+side", faults={1: contact_lands_bottom_in_box})
    root, progress, skills = run(world)
    assert root.status == Status.SUCCESS and world.packed, progress.failure
    assert [s.skill for s in progress.steps] == ["place_first", "contact_place", "take_out", "push", "place_second"]
    assert skills.planned[2].shoe is not None and skills.planned[2].shoe.state is ShoeState.BOTTOM
    assert progress.retries == 1  # the contact drop missed; taking the shoe out is the recovery, not a retry


def test_a_second_shoe_showing_the_first_ones_side_is_taken_out_and_toppled(
        run: RunTree, fake_world: type[FakeWorld]) -> None:
    world = fake_world.of("top+side", faults={1: contact_lands_same_side_in_box})
    root, progress, _ = run(world)
    assert root.status == Status.SUCCESS and world.packed, progress.failure
    assert [s.skill for s in progress.steps][1:4] == ["contact_place", "take_out", "topple_side"]


def test_a_tree_without_take_out_leaves_a_misplaced_shoe_for_a_hand_and_goes_home(
        run: RunTree, fake_world: type[FakeWorld], tmp_path: Path) -> None:
    lines = (TREES / "packing.yaml").read_text().splitlines(keepends=True)
    kept = [line for line in lines if line.strip() != "- subtree: recovery_stage"]
    assert len(kept) == len(lines) - 1
    (tmp_path / "packing.yaml").write_text("".join(kept))
    (tmp_path / "no_take_out.yaml").write_text((TREES / "sports.yaml").read_text())
    world = fake_world.of("top+side", faults={1: contact_lands_bottom_in_box})
    root, progress, skills = run(world, tree=str(tmp_path / "no_take_out.yaml"))
    assert root.status == Status.FAILURE
    assert "box holds" in (progress.failure or "") and "needs a hand" in (progress.failure or "")
    assert decisions.TAKE_OUT not in [s.skill for s in skills.planned]
    assert skills.planned[-1].skill == decisions.GO_HOME


def test_retries_per_step_are_bounded(run: RunTree, fake_world: type[FakeWorld]) -> None:
    world = fake_world.of("side+bottom", faults={n: no_effect for n in range(20)})
    root, progress, skills = run(world)
    assert root.status == Status.FAILURE
    assert "push(bottom->inside) did not achieve its goal after 3 retries" in (progress.failure or "")
    assert [s.skill for s in skills.planned] == ["push"] * 3 + ["go_home"]


def test_retries_per_pair_are_bounded(run: RunTree, fake_world: type[FakeWorld]) -> None:
    # no step exceeds its own limit (2), but the fifth retry exceeds the pair's limit (4)
    faults = {0: no_effect, 2: no_effect, 4: dropped_on_table, 6: dropped_on_table, 7: dropped_on_table}
    world = fake_world.of("bottom+bottom", faults=faults)
    root, progress, _ = run(world)
    assert root.status == Status.FAILURE
    assert "retries exceed the pair's limit" in (progress.failure or "")
    assert progress.retries == 5


def test_planning_refusals_are_bounded_retries(
        fake_skills: type[FakeSkills], run: RunTree, fake_world: type[FakeWorld]) -> None:
    world = fake_world.of("top+side")
    skills = fake_skills(world, refuse=lambda step: step.skill == decisions.PLACE_FIRST)
    root, progress, _ = run(world, skills=skills)
    assert root.status == Status.FAILURE
    assert "place_first(side-inside) did not achieve its goal" in (progress.failure or "")
    assert [s.result for s in progress.steps][:3] == ["planning_failure"] * 3
    assert progress.toppling_count == 0


def test_a_scene_without_a_pair_fails_with_the_count(
        install: Callable[..., PackProgress], tick_until_done: Callable[..., int], static_source: type[StaticSource],
        fake_skills: type[FakeSkills], perceived: Callable[..., PerceivedShoe]) -> None:
    lone = Perception(shoes=(perceived(ShoeState.TOP, None, 0.5, 0.0),))
    spec = load_tree("sports")
    progress = install(source=static_source(lone), skills=fake_skills())
    root = build_tree(spec)
    tick_until_done(root)
    assert root.status == Status.FAILURE
    assert progress.failure == "expected a pair of shoes, perceived 1 on the table and 0 in the box"


def test_perception_failures_are_bounded(
        static_source: type[StaticSource], install: Callable[..., PackProgress], tick_until_done: Callable[..., int],
        fake_skills: type[FakeSkills]) -> None:
    spec = load_tree("sports")
    source = static_source(Perception(problems=("box not found",)))
    progress = install(source=source, skills=fake_skills())
    root = build_tree(spec)
    tick_until_done(root)
    assert root.status == Status.FAILURE
    assert progress.failure == "perception failed 3 times in a row: box not found"


STATES = [(ShoeState.TOP, None), (ShoeState.SIDE, VisibleSide.INSIDE), (ShoeState.SIDE, VisibleSide.OUTSIDE),
          (ShoeState.BOTTOM, None)]


def situations():
    for in_box in (0, 1, 2):
        for states in itertools.product(STATES, repeat=2):
            yield in_box, states


@pytest.mark.parametrize("contact", [True, False])
def test_tree_chooses_the_same_first_step_as_the_reference_in_every_situation(
        contact: bool, fake_skills: type[FakeSkills], install: Callable[..., PackProgress],
        perceived: Callable[..., PerceivedShoe], static_source: type[StaticSource]) -> None:
    spec = load_tree("sports", overrides={"use_contact": contact})
    for in_box, states in situations():
        box = tuple(perceived(s, v, 0.55, 0.27) for s, v in states[:in_box])
        table = tuple(perceived(s, v, 0.45 + 0.2 * i, -0.2) for i, (s, v) in enumerate(states[in_box:]))
        perception = Perception(shoes=table, shoes_in_box=box)
        skills = fake_skills()
        progress = install(source=static_source(perception), skills=skills, use_contact=contact)
        root = build_tree(spec)
        tree = py_trees.trees.BehaviourTree(root)
        tree.setup(timeout=5.0)
        _tick_until_planned(tree, skills)
        tree.shutdown()
        sit = decisions.situation_from(perception)
        expected = decisions.decide(sit, spec.params.replace(use_contact=contact))
        if decisions.is_packed(sit):
            assert root.status == Status.SUCCESS and not skills.planned
        elif expected is None:
            assert [s.skill for s in skills.planned] == [decisions.GO_HOME], (in_box, states)
            assert progress.failure
        else:
            assert skills.planned[0].signature == expected.signature, (in_box, states)


def test_a_contact_drop_that_keeps_missing_hands_the_pair_to_the_toppling_path(
        run: RunTree, fake_world: type[FakeWorld]) -> None:
    # Every contact drop falls back on the table; after the second miss (decisions.NO_CONTACT_AFTER) the pair
    # goes on without the contact method: the top shoe is toppled to its side and placed like a side shoe.
    world = fake_world.of("top+side", faults={n: contact_lands_on_table_top for n in range(1, 3)})
    root, progress, _ = run(world)
    assert root.status == Status.SUCCESS and world.packed
    skills = [s.skill for s in progress.steps]
    assert skills == ["place_first"] + ["contact_place"] * 2 + ["topple_top", "place_second"]
    assert progress.fallbacks and "without the contact method" in progress.fallbacks[0]


def test_open_loop_has_no_fallback_either(run: RunTree, fake_world: type[FakeWorld]) -> None:
    # No retries means no recovery of any kind: the first missed contact drop ends the pair.
    world = fake_world.of("top+side", faults={1: contact_lands_on_table_top})
    root, progress, _ = run(world, max_retries_per_step=0, max_retries_per_pair=0)
    assert root.status == Status.FAILURE and not world.packed
    assert [s.skill for s in progress.steps if s.skill != "go_home"] == ["place_first", "contact_place"]
    assert not progress.fallbacks
    assert progress.failure is not None and "contact_place" in progress.failure


def _tick_until_planned(tree: py_trees.trees.BehaviourTree, skills: Any) -> None:
    """Tick until the tree asked ``skills`` for a plan or ended (a hang guard of 5 s)."""
    def planned_or_done() -> bool:
        if skills.planned or tree.root.status in (Status.FAILURE, Status.SUCCESS):
            return True
        tree.tick()
        return False

    wait_until(planned_or_done, "the tree planning or finishing", timeout=5.0, poll_s=0.0002)


def _touching(world: FakeWorld) -> FakeWorld:
    world.shoes[1].x, world.shoes[1].y = world.shoes[0].x, world.shoes[0].y - 0.105  # 5 mm of table between them
    return world


def test_touching_shoes_are_parted_first_and_the_separation_is_judged_by_the_room_it_made(
        run: RunTree, fake_world: type[FakeWorld]) -> None:
    world = _touching(fake_world.of("side+side-io"))
    root, progress, _ = run(world)
    assert root.status == Status.SUCCESS and world.packed, progress.failure
    assert [(s.skill, s.goal) for s in progress.steps] == [
        ("separate", "achieved"), ("place_first", "achieved"), ("place_second", "achieved")]
    assert progress.retries == 0


def test_a_separation_that_left_the_shoes_touching_is_missed_and_tried_again(
        run: RunTree, fake_world: type[FakeWorld]) -> None:
    world = _touching(fake_world.of("side+side-io", faults={0: no_effect}))
    root, progress, _ = run(world)
    assert root.status == Status.SUCCESS and world.packed, progress.failure
    assert [(s.skill, s.goal) for s in progress.steps][:2] == [("separate", "missed"), ("separate", "achieved")]
    assert progress.retries == 1
