"""A tree's ``side_topple`` reaches the topple planner: the built tree, the station's skill backend, the plan.

A high heel lying on its side (side+side-same) on the in-process simulated station: the tree's first
step is topple_side, and the plan it commands records the calibration it used in its notes. The tree
file's choice must win over the section's own (a high heel's section alone would pick the slender one).
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from typing import Any

import py_trees
import pytest
from py_trees.common import Status

from behaviours.world_model import install_services
from cell.station import DirectStation, StationSkills
from skills.params import SIDE_DEFAULTS, SLENDER_SIDE_DEFAULTS
from skills.plan import MotionPlan
from trees.builder import build_tree
from trees.loader import load_tree


class RecordingSkills:
    """The station's real skill backend, remembering every plan it made."""

    def __init__(self, inner: StationSkills) -> None:
        self.inner = inner
        self.plans: list[MotionPlan] = []
        self.started: list[Any] = []

    def plan(self, *args: Any) -> MotionPlan:
        plan = self.inner.plan(*args)
        self.plans.append(plan)
        return plan

    def start(self, plan: MotionPlan) -> Any:
        execution = self.inner.start(plan)
        self.started.append(execution)
        return execution


@pytest.fixture(scope="module")
def station() -> Iterator[DirectStation]:
    made = DirectStation.create("high_heel", "high_heel")
    yield made
    made.close()


def first_topple_side(station: DirectStation, side_topple: str | None) -> MotionPlan:
    """Run the high-heel tree (``side_topple`` overridden unless None) until topple_side was planned."""
    spec = load_tree("high_heel", overrides=None if side_topple is None else {"side_topple": side_topple})
    station.skills.home()
    station.control.reset("side+side-same", 0)
    py_trees.blackboard.Blackboard.clear()
    skills = RecordingSkills(station.skills)
    install_services(params=spec.params, perception_source=station.perception, skills=skills,
                     health=station.health)
    root = build_tree(spec)
    tree = py_trees.trees.BehaviourTree(root)
    tree.setup(timeout=py_trees.common.Duration.INFINITE)
    deadline = time.monotonic() + 60.0  # perception runs beside the ticks: wait in time, not in ticks
    plan = None
    try:
        while plan is None and root.status not in (Status.SUCCESS, Status.FAILURE) and time.monotonic() < deadline:
            tree.tick()
            plan = next((p for p in skills.plans if p.skill == "topple_side"), None)
            time.sleep(0.002)
    finally:
        root.stop(Status.INVALID)  # cancels the running skill; its execute thread ends a cycle later
        for execution in skills.started:  # the arm is free only once every started skill's thread has ended
            execution.wait(5.0)
    assert plan is not None, f"the tree planned {[p.skill for p in skills.plans]}, no topple_side"
    return plan


@pytest.mark.parametrize(("side_topple", "expected"), [
    ("paper", SIDE_DEFAULTS), ("slender", SLENDER_SIDE_DEFAULTS), ("auto", SLENDER_SIDE_DEFAULTS),
    (None, SLENDER_SIDE_DEFAULTS),  # the shipped high_heel.yaml says slender
])
def test_the_trees_side_topple_is_the_rotation_commanded(station: DirectStation, side_topple: str | None,
                                                         expected: dict[str, float]) -> None:
    notes = first_topple_side(station, side_topple).notes
    assert {k: notes[k] for k in expected} == pytest.approx(expected)
