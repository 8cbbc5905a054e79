"""What the runtime tells the things that watch a pair: recorders (``--record``), MCAP, the HMI's telemetry.

A :class:`PairObserver` hears, in order: ``start_pair`` (a new pair, not a resumed one), ``frame``
(each perception with the camera frame it read), ``tick`` (after every tick of the tree: the live
status), ``plan`` (each checked plan a skill is about to execute), ``step`` (each skill that ended), ``tree`` and ``section`` (after each skill: the tree's
statuses, the section physics the simulator kept), ``summary`` (the pair ended) and ``packml`` (each
state change of the cell). Every method must return quickly and must not raise for the pair's sake:
the pair loop runs the arm. The base class does nothing, so an observer overrides only what it uses;
:class:`Observers` fans one call out to several.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable
from typing import TYPE_CHECKING, Any

import numpy as np
import py_trees
from numpy.typing import NDArray

if TYPE_CHECKING:
    from behaviours.world_model import StepRecord
    from cell.runtime.packml import Transition
    from domain.perceived import Perception
    from hal.messages import RgbdFrame
    from hal.sim.world import CellWorld
    from skills.plan import MotionPlan

log = logging.getLogger(__name__)


class PairObserver:
    """Does nothing on every event; subclasses override what they record or publish."""

    def start_pair(self, index: int) -> object:
        return None

    def frame(self, frame: RgbdFrame, perception: Perception, world_T_camera: NDArray[np.float64]) -> object:
        return None

    def tick(self, root: py_trees.behaviour.Behaviour) -> object:
        return None

    def plan(self, plan: MotionPlan) -> object:
        return None

    def step(self, record: StepRecord) -> object:
        return None

    def tree(self, root: py_trees.behaviour.Behaviour, label: str) -> object:
        return None

    def section(self, world: CellWorld, label: str) -> object:
        return None

    def summary(self, summary: dict[str, Any]) -> object:
        return None

    def packml(self, transition: Transition) -> object:
        return None

    def close(self) -> None:
        """Flush and release what the observer holds (files, publishers); called once, after the run."""

    def written(self, pairs: int) -> str | None:
        """For a recorder: a sentence saying what it wrote where, for the run's last lines (else None)."""
        return None


class Observers(PairObserver):
    """Several observers as one: each hears every event; one that raises is logged and the others still hear it.

    A recorder that fails (a full disk) must not stop the pair on the arm: its error is logged once
    per event kind with the observer's name.
    """

    def __init__(self, observers: Iterable[PairObserver]) -> None:
        self.members = list(observers)
        self._failed: set[tuple[int, str]] = set()

    def _each(self, event: str, *args: Any) -> None:
        for i, member in enumerate(self.members):
            try:
                getattr(member, event)(*args)
            except Exception:
                if (i, event) not in self._failed:
                    self._failed.add((i, event))
                    log.exception("%s.%s failed (logged once; the pair goes on)", type(member).__name__, event)

    def start_pair(self, index: int) -> object:
        self._each("start_pair", index)
        return None

    def frame(self, frame: RgbdFrame, perception: Perception, world_T_camera: NDArray[np.float64]) -> object:
        self._each("frame", frame, perception, world_T_camera)
        return None

    def tick(self, root: py_trees.behaviour.Behaviour) -> object:
        self._each("tick", root)
        return None

    def plan(self, plan: MotionPlan) -> object:
        self._each("plan", plan)
        return None

    def step(self, record: StepRecord) -> object:
        self._each("step", record)
        return None

    def tree(self, root: py_trees.behaviour.Behaviour, label: str) -> object:
        self._each("tree", root, label)
        return None

    def section(self, world: CellWorld, label: str) -> object:
        self._each("section", world, label)
        return None

    def summary(self, summary: dict[str, Any]) -> object:
        self._each("summary", summary)
        return None

    def packml(self, transition: Transition) -> object:
        self._each("packml", transition)
        return None

    def close(self) -> None:
        self._each("close")
