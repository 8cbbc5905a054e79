"""What the runtime holds a station to: :class:`Station` and the parts it hands the runtime.

The pair loop (:mod:`cell.runtime.pairs`), the controller (:mod:`cell.runtime.controller`), fault
injection and the tools type their station as :class:`Station`; :class:`cell.station.DirectStation`
and :class:`cell.station.ZenohStation` implement it (checked by mypy: a station that lacks a part
does not type-check, nothing probes for it at run time). This module imports no simulator, no
transport and no station, so a runtime module and the stations can both import it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Protocol

from behaviours.decisions import Step
from behaviours.guards import DeviceHealth
from behaviours.perceive import PerceptionSource
from behaviours.world_model import PackParams
from domain.perceived import Perception
from hal.interfaces import Gripper, SupervisedArm
from skills.plan import MotionPlan
from skills.results import SkillResult

if TYPE_CHECKING:
    from hal.sim.world import CellWorld


class RunningSkill(Protocol):
    """A started skill (:class:`skills.executor.PlanExecution`, or a wrapper of one).

    ``poll`` returns None while it runs, then its result; ``wait`` the same after waiting up to
    ``timeout``; ``cancel`` stops it and the arm and returns True once it has ended; ``running`` is
    True until it has.
    """

    @property
    def running(self) -> bool: ...

    def poll(self) -> SkillResult | None: ...

    def wait(self, timeout: float | None = None) -> SkillResult | None: ...

    def cancel(self) -> bool: ...


class SkillRunner(Protocol):
    """The station's skills as the runtime and the tree use them: plan a step, start a plan, send the arm home.

    ``plan`` raises :class:`skills.results.SkillPlanningError` when the skill refuses; ``home``
    raises MotionInterrupted when ``interrupted`` names a reason, RuntimeError if the move fails.
    """

    def plan(self, step: Step, perception: Perception, params: PackParams) -> MotionPlan: ...

    def start(self, plan: MotionPlan) -> RunningSkill: ...

    def home(self, speed_scale: float = 0.5, tolerance: float = 1e-3, *,
             interrupted: Callable[[], str | None] | None = None) -> float: ...


class WorldControl(Protocol):
    """Sim-only control of the world per pair: reset, ground truth, what the station holds.

    ``info()`` names the shoe and box types the simulated station holds (``{"shoe": ..., "box": ...,
    "combos": [...]}``); ``combos()`` the combinations it can set up.
    """

    def reset(self, combo: str, seed: int) -> Any: ...

    def dump(self) -> dict[str, Any]: ...

    def combos(self) -> list[str]: ...

    def info(self) -> dict[str, Any]: ...


class Station(Protocol):
    """A cell as the runtime drives it: the arm and gripper, skills, perception, health, world control.

    ``control`` is None on a real station (nothing to reset, no ground truth); ``local_world`` is the
    simulator's world when it runs in this process (for section pictures), else None. ``skills`` may
    be replaced by a wrapper (fault injection counts the skills that start).
    """

    skills: SkillRunner
    description: str

    @property
    def arm(self) -> SupervisedArm: ...

    @property
    def gripper(self) -> Gripper: ...

    @property
    def perception(self) -> PerceptionSource: ...

    @property
    def health(self) -> DeviceHealth: ...

    @property
    def control(self) -> WorldControl | None: ...

    @property
    def local_world(self) -> CellWorld | None: ...

    def close(self) -> None: ...
