"""SkillAction, Assess and the Perceive leaf, tick by tick."""

from __future__ import annotations

import threading
import time
from typing import TYPE_CHECKING

import py_trees
import pytest

from behaviours import decisions
from behaviours import world_model as wm
from behaviours.actions import Assess, SkillAction
from behaviours.perceive import Perceive
from domain.perceived import Perception
from domain.scene import ShoeState, VisibleSide
from skills.results import SkillResult, SkillStatus

if TYPE_CHECKING:
    from collections.abc import Callable

    from behaviours.world_model import PackProgress
    from domain.perceived import PerceivedShoe
    from tests.fakes import FakeSkills, FakeWorld, StaticSource

Status = py_trees.common.Status


def test_skill_action_plans_in_initialise_polls_in_update_and_records(
        fake_skills: type[FakeSkills], install: Callable[..., PackProgress],
        set_perception: Callable[[Perception], None], bottom_and_side: Callable[[], Perception]) -> None:
    skills = fake_skills(polls=2)
    progress = install(skills=skills)
    set_perception(bottom_and_side())
    push = SkillAction(name="Push", skill=decisions.PUSH)
    assert skills.planned == []  # the constructor does nothing
    push.tick_once()
    assert push.status == Status.RUNNING
    assert [s.signature for s in skills.planned] == ["push(bottom->outside)"]
    assert progress.toppling_count == 1 and progress.pending is not None
    push.tick_once()
    assert push.status == Status.RUNNING
    push.tick_once()
    assert push.status == Status.SUCCESS
    assert progress.steps == [wm.StepRecord("push", "success", "done", "bottom", 1.0)]
    assert len(skills.planned) == 1 and skills.executions[0].cancels == 0


def test_skill_action_cancels_when_preempted_and_terminate_is_idempotent(
        fake_skills: type[FakeSkills], install: Callable[..., PackProgress],
        set_perception: Callable[[Perception], None], bottom_and_side: Callable[[], Perception]) -> None:
    skills = fake_skills(polls=10)
    progress = install(skills=skills)
    set_perception(bottom_and_side())
    push = SkillAction(name="Push", skill=decisions.PUSH)
    push.tick_once()
    push.stop(Status.INVALID)
    push.stop(Status.INVALID)
    assert skills.executions[0].cancels == 1
    assert push.status == Status.INVALID
    assert [s.result for s in progress.steps] == ["canceled"]


def test_planning_refusal_fails_on_the_first_tick_without_moving(
        fake_skills: type[FakeSkills], install: Callable[..., PackProgress],
        set_perception: Callable[[Perception], None], bottom_and_side: Callable[[], Perception]) -> None:
    skills = fake_skills(refuse=lambda step: True)
    progress = install(skills=skills)
    set_perception(bottom_and_side())
    push = SkillAction(name="Push", skill=decisions.PUSH)
    push.tick_once()
    assert push.status == Status.FAILURE
    assert skills.executions == [] and progress.toppling_count == 0
    assert progress.steps[0].result == "planning_failure"


def test_a_skill_that_does_not_apply_is_a_precondition_failure(
        fake_skills: type[FakeSkills], install: Callable[..., PackProgress],
        set_perception: Callable[[Perception], None], bottom_and_side: Callable[[], Perception]) -> None:
    skills = fake_skills()
    progress = install(skills=skills)
    set_perception(bottom_and_side())
    action = SkillAction(name="Contact", skill=decisions.CONTACT_PLACE)
    action.tick_once()
    assert action.status == Status.FAILURE
    assert progress.steps[0].result == "precondition_failure" and skills.planned == []


def test_skill_failure_result_is_failure_status(
        fake_skills: type[FakeSkills], install: Callable[..., PackProgress],
        set_perception: Callable[[Perception], None], bottom_and_side: Callable[[], Perception]) -> None:
    class Failing(fake_skills):
        def start(self, plan):  # type: ignore[no-untyped-def]
            execution = super().start(plan)
            execution.result = SkillResult(SkillStatus.EXECUTION_FAILURE, "arm refused")
            return execution

    progress = install(skills=Failing(polls=0))
    set_perception(bottom_and_side())
    push = SkillAction(name="Push", skill=decisions.PUSH)
    push.tick_once()
    assert push.status == Status.FAILURE
    assert progress.steps[0] == wm.StepRecord("push", "execution_failure", "arm refused", "bottom", 0.0)


def test_unknown_skill_is_rejected_at_construction() -> None:
    with pytest.raises(ValueError, match="unknown skill 'fly'"):
        SkillAction(name="Fly", skill="fly")


def test_assess_counts_a_retry_when_the_step_left_the_pair_no_closer(
        install: Callable[..., PackProgress], set_perception: Callable[[Perception], None],
        fake_world: type[FakeWorld]) -> None:
    world = fake_world.of("side+bottom")
    progress = install(world)
    set_perception(world.perceive())
    progress.pending = wm.PendingStep("push(bottom->inside)", remaining_before=3)
    assess = Assess(name="Assess")
    assess.tick_once()
    assert assess.status == Status.SUCCESS and progress.retries == 1
    assert progress.attempts == {"push(bottom->inside)": 1} and progress.pending is None
    world.shoes[1].state, world.shoes[1].visible = ShoeState.SIDE, VisibleSide.INSIDE
    set_perception(world.perceive())
    progress.pending = wm.PendingStep("push(bottom->inside)", remaining_before=3)
    assess.tick_once()
    assert progress.retries == 1 and progress.give_up_reason is None


def test_assess_gives_up_after_too_many_unusable_perceptions(
        install: Callable[..., PackProgress], set_perception: Callable[[Perception], None]) -> None:
    progress = install(max_perception_failures=1)
    assess = Assess(name="Assess")
    set_perception(Perception(problems=("no box",)))
    assess.tick_once()
    assert assess.status == Status.SUCCESS and progress.give_up_reason is None
    assess.tick_once()
    assert progress.give_up_reason == "perception failed 2 times in a row: no box"


def test_perceive_runs_on_a_worker_and_update_only_polls(
        install: Callable[..., PackProgress], perceived: Callable[..., PerceivedShoe]) -> None:
    release = threading.Event()
    seen = Perception(shoes=(perceived(ShoeState.TOP, None, 0.5, 0.0),))

    class Slow:
        def perceive(self) -> Perception:
            release.wait(5.0)
            return seen

    install(source=Slow())
    leaf = Perceive(name="Perceive")
    leaf.setup()
    try:
        leaf.tick_once()
        leaf.tick_once()
        assert not release.is_set() and leaf.status == Status.RUNNING  # both ticks returned, the capture waits
        release.set()
        for _ in range(500):
            leaf.tick_once()
            if leaf.status != Status.RUNNING:
                break
            time.sleep(0.001)
        assert leaf.status == Status.SUCCESS
        client = py_trees.blackboard.Client(name="reader")
        client.register_key(key=wm.PERCEPTION, access=py_trees.common.Access.READ)
        assert client.get(wm.PERCEPTION) is seen
    finally:
        leaf.shutdown()


def test_perceive_turns_an_exception_into_a_reported_problem(install: Callable[..., PackProgress]) -> None:
    class Broken:
        def perceive(self) -> Perception:
            raise OSError("camera unplugged")

    install(source=Broken())
    leaf = Perceive(name="Perceive")
    leaf.setup()
    try:
        for _ in range(500):
            leaf.tick_once()
            if leaf.status != Status.RUNNING:
                break
            time.sleep(0.001)
        client = py_trees.blackboard.Client(name="reader")
        client.register_key(key=wm.PERCEPTION, access=py_trees.common.Access.READ)
        assert client.get(wm.PERCEPTION).problems == ("perception raised OSError: camera unplugged",)
    finally:
        leaf.shutdown()


def test_blackboard_access_is_enforced(install: Callable[..., PackProgress], static_source: type[StaticSource]) -> None:
    install(source=static_source(Perception()))
    leaf = Perceive(name="Perceive")
    with pytest.raises(AttributeError):
        leaf.blackboard.set(wm.PROGRESS, None)
