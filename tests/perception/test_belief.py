"""The pair's tracked handedness: the pair constraint, identity across frames, contradictions."""

from dataclasses import replace

import numpy as np
import pytest

from domain.perceived import PerceivedShoe, Perception
from domain.scene import COMBINATIONS, Handedness, ShoeInScene, ShoePose, ShoeState, VisibleSide
from perception.belief import PairBelief, as_handed, left_evidence
from perception.geometry import INSIDE, OUTSIDE
from perception.oracle import oracle_perception, perceive_shoe
from perception.synth import nominal_size

LEFT, RIGHT = Handedness.LEFT, Handedness.RIGHT
TOP, SIDE, BOTTOM = ShoeState.TOP, ShoeState.SIDE, ShoeState.BOTTOM
OUT, IN = VisibleSide.OUTSIDE, VisibleSide.INSIDE


def seen(hand: Handedness, state: ShoeState, side: VisibleSide | None = None, x: float = 0.4, y: float = -0.2,
         yaw: float = 0.7, cue: float | None = None) -> PerceivedShoe:
    """A shoe as perception reads it: true keypoints; a side shoe's outside/inside peaks give ``cue``
    (log-odds of outside up; None: the true face, clearly)."""
    truth = ShoeInScene("s", hand, "sports", nominal_size("sports"), ShoePose.on_table(x, y, yaw, state, side, hand),
                        state, side)
    shoe = perceive_shoe(truth)
    if state is not SIDE or cue is None:
        return shoe
    conf = list(shoe.confidence)
    conf[OUTSIDE], conf[INSIDE] = 0.5 * np.exp(cue / 2), 0.5 * np.exp(-cue / 2)
    return replace(shoe, confidence=tuple(conf), visible_side=OUT if cue >= 0 else IN)


def frame(*shoes: PerceivedShoe, in_box: int = 0) -> Perception:
    on_table = shoes[:len(shoes) - in_box]
    return Perception(shoes=tuple(on_table), shoes_in_box=tuple(shoes[len(on_table):]))


def sides(perception: Perception) -> list[VisibleSide | None]:
    return [s.visible_side for s in perception.shoes + perception.shoes_in_box]


@pytest.mark.parametrize("hand", [LEFT, RIGHT])
@pytest.mark.parametrize(("state", "side"), [(TOP, None), (BOTTOM, None), (SIDE, OUT), (SIDE, IN)])
@pytest.mark.parametrize("yaw", [0.0, 1.9, -2.6])
def test_the_evidence_of_a_clear_shoe_names_its_handedness(hand: Handedness, state: ShoeState,
                                                           side: VisibleSide | None, yaw: float) -> None:
    evidence = left_evidence(seen(hand, state, side, yaw=yaw))
    assert evidence > 0.5 if hand is LEFT else evidence < -0.5


def test_a_clear_top_shoe_decides_its_partners_faint_side() -> None:
    # the right shoe lies outside up, but its faint cue reads inside up
    top_left = seen(LEFT, TOP, x=0.35)
    side_right = seen(RIGHT, SIDE, OUT, x=0.6, cue=-0.2)
    assert side_right.visible_side is IN
    result = PairBelief().update(frame(top_left, side_right))
    assert sides(result) == [None, OUT]
    assert any("tracked handedness" in note for note in result.notes)
    assert result.ok


def test_a_shoe_keeps_its_handedness_after_the_robot_moved_it() -> None:
    belief = PairBelief()
    belief.update(frame(seen(LEFT, TOP, x=0.35, y=-0.2), seen(RIGHT, SIDE, OUT, x=0.6, y=-0.1, cue=1.5)))
    # topple_top turned the left shoe onto its side 7 cm away; both faint cues now read wrong, the
    # right shoe (unmoved) is read where it was within 1 cm
    toppled = seen(LEFT, SIDE, IN, x=0.40, y=-0.24, cue=0.3)
    still = seen(RIGHT, SIDE, OUT, x=0.605, y=-0.095, cue=-0.3)
    assert [toppled.visible_side, still.visible_side] == [OUT, IN]
    assert sides(belief.update(frame(toppled, still))) == [IN, OUT]
    # the toppled shoe placed in the box: identity by the one that stayed
    placed = seen(LEFT, SIDE, IN, x=0.55, y=0.2, yaw=0.0, cue=0.4)
    assert sides(belief.update(frame(still, placed, in_box=1))) == [OUT, IN]


def test_without_a_clear_identity_nothing_is_carried() -> None:
    belief = PairBelief()
    belief.update(frame(seen(LEFT, TOP, x=0.35), seen(RIGHT, TOP, x=0.6)))
    # both shoes far from where any shoe was: the frame alone decides, as a fresh belief would, here
    # wrongly (the faint cues mislead), where the old belief under a guessed identity could be worse
    moved = frame(seen(LEFT, SIDE, IN, x=0.45, y=0.05, cue=0.4), seen(RIGHT, SIDE, OUT, x=0.75, y=0.1, cue=0.2))
    assert sides(belief.update(moved)) == sides(PairBelief().update(moved)) == [OUT, IN]


def test_a_clear_contradiction_of_an_established_belief_is_perceived_again_not_guessed() -> None:
    belief = PairBelief()
    pair = frame(seen(LEFT, TOP, x=0.35), seen(RIGHT, TOP, x=0.6))
    swapped = frame(as_handed(seen(LEFT, TOP, x=0.35), left=False), as_handed(seen(RIGHT, TOP, x=0.6), left=True))
    belief.update(pair)
    assert belief.update(swapped).ok  # one frame against one frame: no belief to contradict yet, they cancel
    belief = PairBelief()
    belief.update(pair)
    belief.update(pair)  # two clear frames agree: established
    # the same two shoes, each now clearly read as the other hand: a misread, or not the shoes tracked
    again = belief.update(swapped)
    assert not again.ok and all("perceiving again" in p for p in again.problems) and len(again.problems) == 2
    assert left_evidence(again.shoes[0]) > 0 > left_evidence(again.shoes[1])  # the belief still holds for now
    assert belief.update(swapped).ok  # it counted: a contradiction that persists wears the belief down


def test_a_box_shoe_that_stayed_keeps_its_state_but_takes_its_side_from_the_handedness_as_it_grew() -> None:
    """The first shoe lay in the box read inside up (a faint cue, the pair's belief then no better); its
    partner, toppled top up, now shows its flanks clearly: the belief turns, and the shoe that stayed
    in the box shows the side that handedness gives it, not the one it was first read with."""
    belief = PairBelief()
    first = seen(LEFT, SIDE, OUT, x=0.55, y=0.2, yaw=0.0, cue=-0.4)  # truly outside up, read inside up
    partner = seen(RIGHT, SIDE, OUT, x=0.40, y=-0.2, cue=-0.5)  # truly outside up, read inside up too
    assert sides(belief.update(frame(partner, first, in_box=1))) == [IN, IN]  # swapped: both wrong
    toppled = seen(RIGHT, TOP, x=0.45, y=-0.25)  # the partner toppled top up: both flanks in view
    again = belief.update(frame(toppled, first, in_box=1))
    assert sides(again) == [None, OUT]
    assert again.shoes_in_box[0].state is SIDE and again.ok


@pytest.mark.parametrize("combo", COMBINATIONS)
def test_ground_truth_passes_through_unchanged(combo: str) -> None:
    from domain.catalogue.loader import load_box, load_shoe
    from hal.sim.world import CellWorld

    world = CellWorld(load_shoe("sports"), load_box("sports"), seed=3)
    world.reset(combo, 3)
    truth = oracle_perception(world.snapshot())
    result = PairBelief().update(truth)
    assert sides(result) == sides(truth) and result.notes == () and result.ok


def test_more_than_a_pair_is_left_alone() -> None:
    three = frame(seen(LEFT, TOP, x=0.3), seen(LEFT, TOP, x=0.5), seen(RIGHT, SIDE, OUT, x=0.7, cue=-1.0))
    assert PairBelief().update(three) == three
