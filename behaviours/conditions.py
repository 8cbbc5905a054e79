"""Condition leaves: SUCCESS when a named check on the latest perception holds, FAILURE otherwise.

The checks are the pure predicates of :mod:`behaviours.decisions` (state combination, placeable
pair, inside+outside pairing, which shoe goes first...) plus two about the closed loop itself
(``keep_going``, ``no_step_applies``). A perception with problems satisfies no planning check, so
the tree never acts on a scene it could not see.
"""

from __future__ import annotations

from collections.abc import Callable

import py_trees
from py_trees.common import Access, Status

from behaviours import decisions
from behaviours import world_model as wm
from domain.perceived import Perception


def current_situation(perception: Perception | None) -> decisions.Situation | None:
    """The planner's view of the latest perception; None when there is none or it has problems."""
    if perception is None or perception.problems:
        return None
    return decisions.situation_from(perception)


def _keep_going(sit: decisions.Situation | None, params: wm.PackParams, progress: wm.PackProgress) -> bool:
    return progress.failure is None and not (sit is not None and decisions.is_packed(sit))


def _no_step_applies(sit: decisions.Situation | None, params: wm.PackParams,
                     progress: wm.PackProgress) -> bool:
    """The pair cannot go on: no step applies, or one would but this tree tried none (it has no stage for it).

    A step that was tried and failed (refused, missed) falls through to here too; then the loop
    goes on and the next assessment judges it.
    """
    if sit is None or decisions.is_packed(sit):
        return False
    return decisions.decide(sit, params) is None or len(progress.steps) == progress.steps_when_assessed


LoopCheck = Callable[[decisions.Situation | None, wm.PackParams, wm.PackProgress], bool]
LOOP_CHECKS: dict[str, LoopCheck] = {"keep_going": _keep_going, "no_step_applies": _no_step_applies}


def check_names() -> tuple[str, ...]:
    """Every name ``Condition(check=...)`` accepts."""
    return tuple(decisions.PREDICATES) + tuple(LOOP_CHECKS)


class Condition(py_trees.behaviour.Behaviour):
    """A named check on the world model; never RUNNING."""

    def __init__(self, name: str, check: str) -> None:
        super().__init__(name=name)
        if check not in check_names():
            raise ValueError(f"unknown check {check!r} (known: {', '.join(check_names())})")
        self.check = check
        self.blackboard = self.attach_blackboard_client(name=name)
        for key in (wm.PERCEPTION, wm.PARAMS, wm.PROGRESS):
            self.blackboard.register_key(key=key, access=Access.READ)

    def update(self) -> Status:
        sit = current_situation(self.blackboard.get(wm.PERCEPTION))
        params: wm.PackParams = self.blackboard.get(wm.PARAMS)
        if self.check in LOOP_CHECKS:
            ok = LOOP_CHECKS[self.check](sit, params, self.blackboard.get(wm.PROGRESS))
        else:
            ok = sit is not None and decisions.PREDICATES[self.check](sit, params)
        self.feedback_message = f"{self.check}: {'yes' if ok else 'no'}"
        return Status.SUCCESS if ok else Status.FAILURE
