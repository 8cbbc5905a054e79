"""How a retry changes a skill's motion, so that the closed loop never plans the same miss twice.

A step that missed its goal is planned again from a new perception, but when perception was right
the same contact gives the same miss. So the closed loop tells the planner which retry this is and
how the last try of the skill missed (``behaviours.decisions``, ``Step.retry``), and the planner
changes its motion by one rule per skill, growing with each retry. The rules are what the simulator
measured (``scripts/bench_retry_rules.py``: each motion on 40 seeded scenes per type): the change
that turned the most misses into the goal without costing hits.

=====================  ======================================  ======================================
skill                  last try left the shoe as it was        last try turned it too far, or elsewhere
                       (``unchanged``: fell back)              (``overdone``)
=====================  ======================================  ======================================
topple_side (paper)    contact 10 mm further in                turn 0.15 less
topple_side (slender)  press 3 mm deeper, and turn 0.15        press 2 mm shallower
                       further once (every plan that turns
                       0.3 further is refused)
topple_top             turn 0.15 further                       press 2 mm shallower
push                   sweep 15 mm further past the midline, either way
contact_place          release 4 mm further inside (more       release 3 mm less far inside
                       overhang)
place_first/second     its sole 5 mm from its wall, not at the trisection point, either way (the most
                       room for the other shoe)
=====================  ======================================  ======================================

The figures per shoe type, and the changes that lost (pressing harder where the contact point was
what failed, turning less where the shoe fell back), are in docs/skills.md, "Retries".

A pick keeps its motion: a pick that missed is a pose read off, which the new perception corrects. Which shoe and which way (the other shoe of a pair where either would do, the
other face after two tries that left the shoe as it was) is the decisions' part of a retry.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from enum import StrEnum

from skills.params import PickPlaceParams, PushParams, ToppleParams


class MissKind(StrEnum):
    """How a step missed its goal, judged at the next perception."""

    UNCHANGED = "unchanged"
    """The shoe lies as it did before the step (a topple that fell back, a push that slid past)."""
    OVERDONE = "overdone"
    """The shoe changed, but past or beside the goal (turned onto the wrong face, rolled away)."""


@dataclass(frozen=True)
class Retry:
    """The ``attempt``-th retry of a skill in this pair (1 = the first), after a miss of kind ``last``."""

    attempt: int
    last: MissKind

    def __post_init__(self) -> None:
        if self.attempt < 1:
            raise ValueError(f"a retry's attempt counts from 1, got {self.attempt}")


TOPPLE_INSET_STEP = 0.010
TOPPLE_PRESS_DEEPER = 0.003
TOPPLE_PRESS_SHALLOWER = 0.002
TOPPLE_TURN_STEP = 0.15
PUSH_FURTHER = 0.015
CONTACT_FURTHER_IN = 0.004
CONTACT_LESS_IN = 0.003
MIN_PRESS = 0.001
"""A topple's fingertip always presses into the shoe a little: without interference it slides off."""


def retried_side_topple(params: ToppleParams, retry: Retry | None, slender: bool) -> ToppleParams:
    """topple_side's calibrated parameters (``with_defaults`` done) for ``retry`` (unchanged for None);
    ``slender``: the slender rotation's calibration is in use."""
    if retry is None:
        return params
    inset, press, overshoot = params.calibration()
    n = retry.attempt
    if slender:
        if retry.last is MissKind.UNCHANGED:  # one turn step only: 0.3 further every plan is refused
            return replace(params, press_depth=press + TOPPLE_PRESS_DEEPER * n, overshoot=overshoot + TOPPLE_TURN_STEP)
        return replace(params, press_depth=max(MIN_PRESS, press - TOPPLE_PRESS_SHALLOWER * n))
    if retry.last is MissKind.UNCHANGED:
        return replace(params, contact_inset=inset + TOPPLE_INSET_STEP * n)
    return replace(params, overshoot=max(0.0, overshoot - TOPPLE_TURN_STEP * n))


def retried_top_topple(params: ToppleParams, retry: Retry | None) -> ToppleParams:
    """topple_top's calibrated parameters (``with_defaults`` done) for ``retry`` (unchanged for None)."""
    if retry is None:
        return params
    _, press, overshoot = params.calibration()
    n = retry.attempt
    if retry.last is MissKind.UNCHANGED:
        return replace(params, overshoot=overshoot + TOPPLE_TURN_STEP * n)
    return replace(params, press_depth=max(MIN_PRESS, press - TOPPLE_PRESS_SHALLOWER * n))


def retried_push(params: PushParams, retry: Retry | None) -> PushParams:
    """A push's parameters for ``retry`` (unchanged for None): further past the midline, whatever the miss."""
    if retry is None:
        return params
    return replace(params, push_past_midline=params.push_past_midline + PUSH_FURTHER * retry.attempt)


def retried_offset(offset: float, retry: Retry | None) -> float:
    """A contact drop's offset inside wall C for ``retry`` (unchanged for None)."""
    if retry is None:
        return offset
    n = retry.attempt
    return offset + (CONTACT_FURTHER_IN * n if retry.last is MissKind.UNCHANGED else -CONTACT_LESS_IN * n)


SOLE_AGAINST_WALL = 0.005
"""A retried side placement puts the shoe's sole this far from its wall (``PickPlaceParams.sole_clearance``)."""


def retried_placement(params: PickPlaceParams, retry: Retry | None) -> PickPlaceParams:
    """A side placement's parameters for ``retry`` (unchanged for None): the sole against its wall, not at the
    trisection point, leaving the other shoe the most room (a second shoe placed at the trisection point had
    come to rest tilted on the first, again and again, when the first lay a little towards the middle)."""
    if retry is None or params.sole_clearance is not None:
        return params
    return replace(params, sole_clearance=SOLE_AGAINST_WALL)
