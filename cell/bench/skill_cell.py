"""A simulated cell for one skill at a time: CellWorld + SimArm + SimGripper + oracle perception.

The skill benchmark (scripts/bench_skills.py) and the skill integration tests run planners on it:
the real planners and executor against the simulated devices, with no tree and no zenoh.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from domain.catalogue import load_box, load_shoe
from domain.perceived import PerceivedShoe
from domain.scene import ShoeInScene
from hal.robot import default_robot
from hal.sim.clock import SimClock
from hal.sim.devices import SimArm, SimGripper
from hal.sim.world import CellWorld
from perception.oracle import oracle_perception
from skills.executor import execute_plan
from skills.plan import MotionPlan, SkillContext
from skills.results import SkillResult


@dataclass
class SimCell:
    world: CellWorld
    arm: SimArm
    gripper: SimGripper

    def context(self) -> SkillContext:
        return SkillContext(
            oracle_perception(self.world.snapshot()), np.array(self.arm.read_state().q), default_robot()
        )

    def truth(self, name: str) -> ShoeInScene:
        return next(s for s in self.world.snapshot().shoes if s.name == name)

    def run(
        self,
        plan_for: Callable[[SkillContext, PerceivedShoe], MotionPlan],
        name: str,
    ) -> tuple[MotionPlan, SkillResult]:
        """Plan for the perceived shoe (on the table or in the box) that is ground-truth shoe ``name`` and execute it."""
        ctx = self.context()
        truth = self.truth(name)
        shoe = min(
            (*ctx.perception.shoes, *ctx.perception.shoes_in_box),
            key=lambda s: float(np.linalg.norm(s.position[:2] - np.array(truth.pose.position[:2]))),
        )
        plan = plan_for(ctx, shoe)
        return plan, execute_plan(plan, self.arm, self.gripper)


def sim_cell(shoe_type: str, combo: str, seed: int = 0) -> SimCell:
    robot = default_robot()
    shoe = load_shoe(shoe_type)
    world = CellWorld(shoe, load_box(shoe.default_box), robot, seed=seed)
    world.reset(combo)
    arm = SimArm(robot, world, SimClock(math.inf))
    arm.connect()
    gripper = SimGripper(world, arm)
    gripper.connect()
    return SimCell(world, arm, gripper)
