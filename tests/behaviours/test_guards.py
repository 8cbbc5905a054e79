"""The eternal safety guard halts the running skill within one tick."""

from __future__ import annotations

from typing import TYPE_CHECKING

import py_trees
import pytest

from behaviours import decisions
from behaviours.actions import SkillAction
from behaviours.guards import DeviceHealth, create_safety_guard_subtree
from hal.interfaces import DeviceUnavailableError
from hal.messages import ArmMode, JointState

if TYPE_CHECKING:
    from collections.abc import Callable

    from behaviours.world_model import PackProgress
    from domain.perceived import Perception
    from tests.fakes import FakeHealth, FakeSkills

    GuardedPush = Callable[[FakeHealth], tuple[py_trees.behaviour.Behaviour, SkillAction, FakeSkills, object]]

Status = py_trees.common.Status


@pytest.fixture
def guarded_push(fake_skills: type[FakeSkills], install: Callable[..., PackProgress],
                 set_perception: Callable[[Perception], None],
                 bottom_and_side: Callable[[], Perception]) -> GuardedPush:
    """``guarded_push(health)``: a long push under the safety guard, on fakes reporting ``health``."""

    def make(health: FakeHealth) -> tuple[py_trees.behaviour.Behaviour, SkillAction, FakeSkills, object]:
        skills = fake_skills(polls=100)
        progress = install(skills=skills, health=health)
        set_perception(bottom_and_side())
        push = SkillAction(name="Push", skill=decisions.PUSH)
        return create_safety_guard_subtree(name="Guard", child=push), push, skills, progress

    return make


def test_protective_stop_halts_the_running_skill_within_one_tick(
        fake_health: type[FakeHealth], guarded_push: GuardedPush) -> None:
    health = fake_health()
    guard, push, skills, progress = guarded_push(health)
    guard.tick_once()
    guard.tick_once()
    assert (guard.status, push.status) == (Status.RUNNING, Status.RUNNING)
    health.problem = "arm in protective_stop"
    guard.tick_once()
    assert guard.status == Status.FAILURE
    assert push.status == Status.INVALID
    assert skills.executions[0].cancels == 1
    assert progress.halt_reason == "halted by the safety guard: arm in protective_stop"


def test_missing_device_halts_too(fake_health: type[FakeHealth], guarded_push: GuardedPush) -> None:
    health = fake_health()
    guard, _push, skills, progress = guarded_push(health)
    guard.tick_once()
    health.missing = ("camera",)
    guard.tick_once()
    assert guard.status == Status.FAILURE and skills.executions[0].cancels == 1
    assert progress.halt_reason == "halted by the safety guard: device missing: camera"


def test_guard_never_starts_the_child_when_unsafe(fake_health: type[FakeHealth], guarded_push: GuardedPush) -> None:
    health = fake_health()
    health.problem = "arm in emergency_stop"
    guard, _push, skills, _ = guarded_push(health)
    guard.tick_once()
    assert guard.status == Status.FAILURE and skills.planned == []


class Arm:
    def __init__(self, mode: ArmMode | None) -> None:
        self.mode = mode
        self.is_connected = True

    def device_present(self) -> bool:
        return True

    def read_state(self) -> JointState:
        if self.mode is None:
            raise DeviceUnavailableError("no arm on shoepack/cell0/arm/state")
        return JointState(q=(0.0,) * 6, mode=self.mode)


def test_device_health_reads_arm_mode_and_presence() -> None:
    arm = Arm(ArmMode.MOVING)
    camera = type("Cam", (), {"is_connected": True, "device_present": lambda self: False})()
    gripper = type("Grip", (), {"is_connected": False, "device_present": lambda self: True})()
    health = DeviceHealth(arm, {"arm": arm, "camera": camera, "gripper": gripper})  # type: ignore[arg-type, dict-item]
    assert health.arm_problem() is None
    assert health.missing_devices() == ("camera", "gripper")  # gone, and disconnected here
    arm.mode = ArmMode.PROTECTIVE_STOP
    assert health.arm_problem() == "arm in protective_stop"
    arm.mode = None
    assert health.arm_problem() == "arm state unavailable: no arm on shoepack/cell0/arm/state"
