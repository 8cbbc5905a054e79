"""Scripted stand-ins for the station: an abstract world of two shoes, its perception, skills, health.

Imported only by ``tests/conftest.py``, which hands them to the behaviour and tree tests as fixtures.

The world changes only when a scripted skill execution finishes, by the transition the skill is
meant to have, unless the test scripted a fault for that execution (over-rotation, a drop, ...).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import py_trees

from behaviours import decisions
from behaviours import world_model as wm
from domain.perceived import PerceivedBox, PerceivedShoe, Perception
from domain.scene import ShoeState, VisibleSide
from skills.results import SkillPlanningError, SkillResult, SkillStatus

BOX_CENTER = np.array([0.55, 0.27, 0.0])

COMBO_STATES: dict[str, tuple[tuple[ShoeState, VisibleSide | None], ...]] = {
    "top+top": ((ShoeState.TOP, None), (ShoeState.TOP, None)),
    "top+side": ((ShoeState.TOP, None), (ShoeState.SIDE, VisibleSide.INSIDE)),
    "top+bottom": ((ShoeState.TOP, None), (ShoeState.BOTTOM, None)),
    "side+side-io": ((ShoeState.SIDE, VisibleSide.INSIDE), (ShoeState.SIDE, VisibleSide.OUTSIDE)),
    "side+side-same": ((ShoeState.SIDE, VisibleSide.OUTSIDE), (ShoeState.SIDE, VisibleSide.OUTSIDE)),
    "side+bottom": ((ShoeState.SIDE, VisibleSide.OUTSIDE), (ShoeState.BOTTOM, None)),
    "bottom+bottom": ((ShoeState.BOTTOM, None), (ShoeState.BOTTOM, None)),
}
PAPER_TOPPLES_CONTACT = {"top+top": 1, "top+side": 0, "top+bottom": 1, "side+side-same": 1,
                         "side+side-io": 0, "side+bottom": 1, "bottom+bottom": 2}
PAPER_TOPPLES_NO_CONTACT = {"top+top": 2, "top+side": 1, "top+bottom": 2, "side+side-same": 2,
                            "side+side-io": 0, "side+bottom": 1, "bottom+bottom": 2}


def params(**changes: Any) -> wm.PackParams:
    base = wm.PackParams(use_contact=True, contact_offset_m=0.01, grip_pressure=0.8, speed_scale=1.0,
                         reorient_shoe=wm.ReorientChoice.NEAREST_BOX, preferred_side=VisibleSide.OUTSIDE,
                         max_retries_per_step=2, max_retries_per_pair=4, max_steps_per_pair=12,
                         max_perception_failures=2)
    return base.replace(**changes)


def perceived(state: ShoeState, visible: VisibleSide | None, x: float, y: float) -> PerceivedShoe:
    return PerceivedShoe(keypoints=np.zeros((5, 3)), visible=(True,) * 5, confidence=(1.0,) * 5, state=state,
                         visible_side=visible, position=np.array([x, y, 0.0]), yaw=0.0, width=0.1,
                         height=0.1, length=0.28)


@dataclass
class Shoe:
    state: ShoeState
    visible: VisibleSide | None
    x: float
    y: float
    in_box: bool = False


Fault = Callable[["FakeWorld", Shoe, decisions.Step], None]


@dataclass
class FakeWorld:
    """Two abstract shoes and a box; ``faults[n]`` replaces the outcome of the n-th execution (0-based)."""

    shoes: list[Shoe]
    faults: dict[int, Fault] = field(default_factory=dict)
    executions: int = 0
    perceptions: int = 0
    table_order: list[Shoe] = field(default_factory=list)
    box_order: list[Shoe] = field(default_factory=list)

    @classmethod
    def of(cls, combo: str, faults: dict[int, Fault] | None = None) -> FakeWorld:
        (s1, v1), (s2, v2) = COMBO_STATES[combo]
        return cls([Shoe(s1, v1, 0.45, -0.05), Shoe(s2, v2, 0.65, -0.30)], faults or {})  # 15 cm apart

    def perceive(self) -> Perception:
        self.perceptions += 1
        self.table_order = [s for s in self.shoes if not s.in_box]
        self.box_order = [s for s in self.shoes if s.in_box]
        box = PerceivedBox(p_a=BOX_CENTER, p_b=BOX_CENTER, p_c=BOX_CENTER, center=BOX_CENTER,
                           x_axis=np.array([1.0, 0, 0]), y_axis=np.array([0, 1.0, 0]), size=(0.3, 0.2, 0.1))
        return Perception(shoes=tuple(perceived(s.state, s.visible, s.x, s.y) for s in self.table_order),
                          box=box, shoes_in_box=tuple(replace(perceived(s.state, s.visible, 0.55, 0.27), yaw=np.pi * i)
                                                      for i, s in enumerate(self.box_order)))  # head to toe

    def apply(self, step: decisions.Step) -> None:
        """What the skill is meant to do, or the scripted fault for this execution."""
        n, self.executions = self.executions, self.executions + 1
        if step.shoe is None:
            return
        shoe = (self.box_order if step.skill == decisions.TAKE_OUT else self.table_order)[step.shoe.index]
        if n in self.faults:
            self.faults[n](self, shoe, step)
            return
        if step.skill in (decisions.PUSH, decisions.TOPPLE_TOP):
            shoe.state, shoe.visible = ShoeState.SIDE, step.want_visible
        elif step.skill == decisions.TOPPLE_SIDE:
            shoe.state, shoe.visible = ShoeState.TOP, None
        elif step.skill == decisions.TAKE_OUT:
            shoe.in_box, shoe.x, shoe.y = False, 0.30, 0.15  # set down on free table as it lay
        elif step.skill == decisions.SEPARATE:
            shoe.x, shoe.y = 0.30, 0.15  # off the shoe it touched, as it lay
        elif step.skill == decisions.CONTACT_PLACE_FIRST:  # tips onto its side against wall B
            shoe.state, shoe.visible, shoe.in_box = ShoeState.SIDE, step.want_visible, True
        elif step.skill == decisions.CONTACT_PLACE:
            first = self.box_order[0].visible
            shoe.state, shoe.visible, shoe.in_box = ShoeState.SIDE, None if first is None else first.opposite(), True
        else:
            shoe.in_box = True

    @property
    def packed(self) -> bool:
        sit = decisions.Situation(box=tuple(decisions.ShoeView(s.state, s.visible, True) for s in self.shoes
                                            if s.in_box))
        return all(s.in_box for s in self.shoes) and decisions.is_packed(sit)


class ScriptedExecution:
    """Finishes after ``polls`` polls with ``result``; counts cancels."""

    def __init__(self, on_done: Callable[[], None] | None = None, polls: int = 2,
                 result: SkillResult | None = None) -> None:
        self.on_done = on_done
        self.polls_left = polls
        self.result = result or SkillResult(SkillStatus.SUCCESS, "done", robot_time_s=1.0)
        self.cancels = 0
        self.finished = False

    def poll(self) -> SkillResult | None:
        if self.cancels:
            return SkillResult(SkillStatus.CANCELED, "cancelled")
        if self.polls_left > 0:
            self.polls_left -= 1
            return None
        if not self.finished and self.on_done is not None:
            self.on_done()
        self.finished = True
        return self.result

    def cancel(self) -> bool:
        self.cancels += 1
        return True


class FakeSkills:
    """Plans are the steps themselves; executions apply the world transition when they finish."""

    def __init__(self, world: FakeWorld | None = None, polls: int = 1,
                 refuse: Callable[[decisions.Step], bool] | None = None) -> None:
        self.world = world
        self.polls = polls
        self.refuse = refuse
        self.planned: list[decisions.Step] = []
        self.executions: list[ScriptedExecution] = []

    def plan(self, step: decisions.Step, perception: Perception, params: wm.PackParams) -> decisions.Step:
        self.planned.append(step)
        if self.refuse is not None and self.refuse(step):
            raise SkillPlanningError(SkillStatus.PLANNING_FAILURE, f"no motion for {step.signature}")
        return step

    def start(self, plan: decisions.Step) -> ScriptedExecution:
        world = self.world
        execution = ScriptedExecution(None if world is None else (lambda: world.apply(plan)), self.polls)
        self.executions.append(execution)
        return execution


class FakeHealth:
    def __init__(self) -> None:
        self.problem: str | None = None
        self.missing: tuple[str, ...] = ()

    def arm_problem(self) -> str | None:
        return self.problem

    def missing_devices(self) -> tuple[str, ...]:
        return self.missing


class StaticSource:
    def __init__(self, perception: Perception) -> None:
        self.perception = perception

    def perceive(self) -> Perception:
        return self.perception


def install(world: FakeWorld | None = None, skills: FakeSkills | None = None, health: FakeHealth | None = None,
            source: Any = None, **param_changes: Any) -> wm.PackProgress:
    """Fresh blackboard with the fakes installed; returns the progress record."""
    py_trees.blackboard.Blackboard.clear()
    return wm.install_services(params=params(**param_changes), perception_source=source or world,
                               skills=skills or FakeSkills(world), health=health or FakeHealth())


def tick_until_done(root: py_trees.behaviour.Behaviour, max_ticks: int = 2000) -> int:
    """Tick until the root is no longer RUNNING (waiting a little for perception threads); returns ticks."""
    tree = py_trees.trees.BehaviourTree(root)
    tree.setup(timeout=5.0)
    try:
        for n in range(1, max_ticks + 1):
            tree.tick()
            if root.status not in (py_trees.common.Status.RUNNING, py_trees.common.Status.INVALID):
                return n
            time.sleep(0.0002)
        raise AssertionError(f"tree still running after {max_ticks} ticks")
    finally:
        tree.shutdown()
