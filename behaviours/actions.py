"""Action leaves: run a registered skill, judge the last step, give up with a reason.

``SkillAction`` is generic: which shoe it moves and with what goal comes from
:func:`behaviours.decisions.step_for`; planning and execution come from the station's skill
backend on the blackboard (``/pack/skills``), so a tree can be built and rendered with no station
and tested with scripted backends. Lifecycle: ``initialise`` plans and starts the execution,
``update`` polls it, ``terminate`` cancels it when preempted (safe to call twice).

The closed loop is judged by ``Assess`` after the next perception, not by the skill's own status:
a step counts as retried when the world it left is no closer to packed (in steps along the ideal
path) than it promised, whatever the skill reported. An over-rotated topple that happens to give
the pair what it needed is no retry; a drop on the table is.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any, Protocol

import py_trees
from py_trees.common import Access, Status

from behaviours import decisions
from behaviours import world_model as wm
from behaviours.conditions import current_situation
from domain.perceived import Perception
from skills.results import SkillPlanningError, SkillResult, SkillStatus


def attach_client(behaviour: py_trees.behaviour.Behaviour, *, read: tuple[str, ...] = (),
                  write: tuple[str, ...] = ()) -> py_trees.blackboard.Client:
    """A blackboard client for ``behaviour`` with exactly these keys readable and writable."""
    client = behaviour.attach_blackboard_client(name=behaviour.name)
    for key in read:
        client.register_key(key=key, access=Access.READ)
    for key in write:
        client.register_key(key=key, access=Access.WRITE)
    return client


class SkillExecution(Protocol):
    """A started skill: ``poll`` returns None while it runs, then its result.

    ``cancel`` stops it and the arm at once and returns True once it has ended (its result, e.g.
    CANCELED with the robot time it took, is then what ``poll`` gives), False if it is still running
    after its own bounded wait.
    """

    def poll(self) -> SkillResult | None: ...

    def cancel(self) -> bool: ...


class SkillBackend(Protocol):
    """The station's skills: plan a step on the latest perception, then start the plan.

    ``plan`` raises :class:`skills.results.SkillPlanningError` when the skill refuses.
    """

    def plan(self, step: decisions.Step, perception: Perception, params: wm.PackParams) -> Any: ...

    def start(self, plan: Any) -> SkillExecution: ...


class SkillAction(py_trees.behaviour.Behaviour):
    """Run one registered skill to its end; SUCCESS if the skill succeeded, FAILURE otherwise."""

    def __init__(self, name: str, skill: str) -> None:
        super().__init__(name=name)
        if skill not in decisions.SKILLS:
            raise ValueError(f"unknown skill {skill!r} (known: {', '.join(decisions.SKILLS)})")
        self.skill = skill
        self.blackboard = attach_client(self, read=(wm.PERCEPTION, wm.PARAMS, wm.SKILLS), write=(wm.PROGRESS,))
        self._execution: SkillExecution | None = None
        self._result: SkillResult | None = None
        self._step: decisions.Step | None = None

    def initialise(self) -> None:
        self._execution, self._result, self._step = None, None, None
        perception: Perception | None = self.blackboard.get(wm.PERCEPTION)
        params: wm.PackParams = self.blackboard.get(wm.PARAMS)
        progress: wm.PackProgress = self.blackboard.get(wm.PROGRESS)
        sit = current_situation(perception)
        try:
            if self.skill != decisions.GO_HOME and sit is None:
                raise decisions.NoStep("no valid perception to plan on")
            refused = tuple(progress.refused.get(self.skill, ()))
            step = decisions.step_for(self.skill, sit or decisions.Situation(), params, refused, tuple(progress.misses))
        except decisions.NoStep as exc:
            self._result = SkillResult(SkillStatus.PRECONDITION_FAILURE, str(exc))
            return
        self._step = step
        if step.shoe is not None and sit is not None:
            progress.pending = wm.PendingStep(step.signature, decisions.remaining_steps(sit, params), step.skill,
                                              step.shoe.xy, step.shoe.key)
        backend: SkillBackend = self.blackboard.get(wm.SKILLS)
        try:
            plan = backend.plan(step, perception or Perception(), params)
            self._execution = backend.start(plan)
        except SkillPlanningError as exc:
            self._result = exc.as_result()
            if progress.pending is not None:
                progress.pending = replace(progress.pending, ran=False)
            if self._result.status is SkillStatus.PLANNING_FAILURE and step.shoe is not None:
                progress.refused.setdefault(self.skill, []).append(step.shoe.xy)
            return
        if step.toppling:
            progress.toppling_count += 1
        self.feedback_message = f"running {step.signature}"

    def update(self) -> Status:
        if self._result is None:
            if self._execution is None:
                return Status.FAILURE
            result = self._execution.poll()
            if result is None:
                return Status.RUNNING
            self._execution, self._result = None, result
        self._record(self._result)
        self.feedback_message = f"{self.skill}: {self._result.status} {self._result.message}".strip()
        return Status.SUCCESS if self._result.ok else Status.FAILURE

    def terminate(self, new_status: Status) -> None:
        """Preempted (a guard, an operator's hold or stop): cancel the skill, which stops the arm now.

        The step is recorded as canceled with what the skill says of it (the motion it cut short, the
        robot time it took) once it has ended; if it could not be ended, the record says so.
        """
        if new_status == Status.INVALID and self._execution is not None:
            execution, self._execution = self._execution, None
            ended = execution.cancel()
            said = execution.poll() if ended else None
            if said is None or said.status is not SkillStatus.CANCELED:
                message = "preempted by the tree" if ended else "preempted by the tree; the skill did not end"
                said = SkillResult(SkillStatus.CANCELED, message, 0.0 if said is None else said.robot_time_s)
            self._record(said)
            self.feedback_message = f"{self.skill}: cancelled"

    def _record(self, result: SkillResult) -> None:
        progress: wm.PackProgress = self.blackboard.get(wm.PROGRESS)
        shoe = None if self._step is None or self._step.shoe is None else self._step.shoe.key
        progress.steps.append(wm.StepRecord(self.skill, str(result.status), result.message, shoe,
                                            result.robot_time_s))


class Assess(py_trees.behaviour.Behaviour):
    """After each perception: judge the last step, count retries, give up when a limit is reached.

    Two misses change the strategy instead (:func:`_fallback`): when the contact drop keeps missing (a
    shoe that jams on the rim or bounces back out), the pair goes on without the contact method,
    toppling the top shoe to its side and placing it like any side shoe; when top shoes will not
    topple, one goes first into the box by a contact drop. A switch lasts for this pair. It is a
    recovery, so a tree without retries (``max_retries_per_step = 0``: the paper's open loop) has
    none: its first missed step ends the pair, whatever the step.
    """

    def __init__(self, name: str) -> None:
        super().__init__(name=name)
        self.blackboard = attach_client(self, read=(wm.PERCEPTION,), write=(wm.PROGRESS, wm.PARAMS))

    def update(self) -> Status:
        perception: Perception | None = self.blackboard.get(wm.PERCEPTION)
        params: wm.PackParams = self.blackboard.get(wm.PARAMS)
        progress: wm.PackProgress = self.blackboard.get(wm.PROGRESS)
        progress.steps_when_assessed = len(progress.steps)
        sit = current_situation(perception)
        if sit is None:
            progress.perception_failures += 1
            problems = "; ".join(perception.problems) if perception is not None else "no perception"
            progress.perception_problems.append(problems)
            if progress.perception_failures > params.max_perception_failures:
                progress.give_up_reason = (f"perception failed {progress.perception_failures} times in a row: "
                                           f"{problems}")
            self.feedback_message = f"perception unusable: {problems}"
            return Status.SUCCESS
        progress.perception_failures = 0
        pending, progress.pending = progress.pending, None
        if pending is not None:
            now = decisions.remaining_steps(sit, params)
            if pending.skill in decisions.RELOCATING_SKILLS:  # its goal is room to work, which the ideal path takes as given
                missed = decisions.crowded(sit) or now > pending.remaining_before
            else:
                missed = now > pending.remaining_before - 1
            if progress.steps:
                progress.steps[-1] = replace(progress.steps[-1], goal="missed" if missed else "achieved")
            if missed:
                if pending.ran and pending.xy is not None:
                    progress.misses.append(wm.Miss(pending.skill, pending.xy, decisions.miss_kind(sit, pending)))
                progress.retries += 1
                tries = progress.attempts[pending.signature] = progress.attempts.get(pending.signature, 0) + 1
                fallback = _fallback(pending, tries, params, progress)
                if fallback is not None:
                    changes, why = fallback
                    self.blackboard.set(wm.PARAMS, params.replace(**changes))
                    progress.fallbacks.append(why)
                elif tries > params.max_retries_per_step:
                    progress.give_up_reason = (f"{pending.signature} did not achieve its goal after "
                                               f"{tries} retries (now {decisions.combination(sit)})")
                elif progress.retries > params.max_retries_per_pair:
                    progress.give_up_reason = f"{progress.retries} retries exceed the pair's limit"
        if (progress.give_up_reason is None and not decisions.is_packed(sit)
                and len(progress.steps) >= params.max_steps_per_pair):
            progress.give_up_reason = f"{len(progress.steps)} steps without packing the pair"
        self.feedback_message = (f"{decisions.combination(sit)}, {progress.retries} retries"
                                 if progress.give_up_reason is None else progress.give_up_reason)
        return Status.SUCCESS


def _tries_of(progress: wm.PackProgress, skill: str) -> int:
    """Failed tries of ``skill`` in the pair so far, whatever shoe or side they were for."""
    return sum(n for signature, n in progress.attempts.items() if signature.startswith(f"{skill}("))


def _fallback(pending: wm.PendingStep, tries: int, params: wm.PackParams,
              progress: wm.PackProgress) -> tuple[dict[str, bool], str] | None:
    """The strategy change a missed step calls for, as parameter changes and why; None: retry or give up.

    Only a tree with retries changes strategy (the open loop has none). Contact drops that missed
    :data:`decisions.NO_CONTACT_AFTER` times in the pair: the rest of the pair goes without the contact method.
    Top -> side topples that failed
    :data:`decisions.FIRST_BY_CONTACT_AFTER` times in the pair (either shoe, either side): with the
    contact method a top shoe goes first into the box by a drop over wall B, no topple needed.
    """
    if params.max_retries_per_step == 0 or not params.use_contact:
        return None
    drops = _tries_of(progress, decisions.CONTACT_PLACE)
    if pending.skill == decisions.CONTACT_PLACE and drops >= decisions.NO_CONTACT_AFTER:
        return {"use_contact": False}, f"{decisions.CONTACT_PLACE} missed {drops} times: going on without the contact method"
    topples = _tries_of(progress, decisions.TOPPLE_TOP)
    if pending.skill == decisions.TOPPLE_TOP and not params.first_by_contact and topples >= decisions.FIRST_BY_CONTACT_AFTER:
        return {"first_by_contact": True}, (f"{decisions.TOPPLE_TOP} failed {topples} times: a top shoe goes first "
                                            "into the box by a contact drop over wall B")
    return None


class GiveUp(py_trees.behaviour.Behaviour):
    """Record why no step applies to the perceived pair; the loop then ends and the tree fails safely."""

    def __init__(self, name: str) -> None:
        super().__init__(name=name)
        self.blackboard = attach_client(self, read=(wm.PERCEPTION, wm.PARAMS), write=(wm.PROGRESS,))

    def update(self) -> Status:
        progress: wm.PackProgress = self.blackboard.get(wm.PROGRESS)
        sit = current_situation(self.blackboard.get(wm.PERCEPTION))
        reason = ("no usable perception" if sit is None else decisions.explain(sit, self.blackboard.get(wm.PARAMS)))
        progress.give_up_reason = progress.give_up_reason or reason
        self.feedback_message = progress.give_up_reason
        return Status.SUCCESS


class ReportFailure(py_trees.behaviour.Behaviour):
    """Always FAILURE: the pair could not be packed; the reason is in the progress record and feedback."""

    def __init__(self, name: str) -> None:
        super().__init__(name=name)
        self.blackboard = attach_client(self, write=(wm.PROGRESS,))

    def update(self) -> Status:
        progress: wm.PackProgress = self.blackboard.get(wm.PROGRESS)
        if progress.failure is None:
            progress.give_up_reason = "the packing loop ended without a packed pair"
        self.feedback_message = progress.failure or ""
        return Status.FAILURE
