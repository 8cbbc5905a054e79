"""What the packing tree knows and remembers: blackboard keys, per-shoe-type parameters, progress.

Every leaf reaches these through a blackboard client that registers only the keys it needs, with
READ or WRITE access, so a reader of a behaviour's ``__init__`` sees what it touches. The values:

- ``/pack/perception``: the latest :class:`domain.perceived.Perception` (written by ``Perceive``).
- ``/pack/progress``: a :class:`PackProgress`, the pair's running record (steps, topples, retries,
  the step awaiting judgement, why the tree gave up).
- ``/pack/params``: the :class:`PackParams` of the shoe type (from the tree file).
- ``/pack/perception_source``, ``/pack/skills``, ``/pack/health``: the station's services
  (set by whoever runs the tree; see :func:`install_services`).
"""

from __future__ import annotations

from dataclasses import MISSING, dataclass, field, fields
from enum import StrEnum
from typing import Any

import py_trees

from domain.scene import VisibleSide
from skills.params import SideRotation
from skills.retry import MissKind

NAMESPACE = "/pack"
PERCEPTION = "/pack/perception"
PROGRESS = "/pack/progress"
PARAMS = "/pack/params"
PERCEPTION_SOURCE = "/pack/perception_source"
SKILLS = "/pack/skills"
HEALTH = "/pack/health"


class ReorientChoice(StrEnum):
    """Which shoe of a pair a reorientation or the first placement picks when either would do."""

    NEAREST_BOX = "nearest_box"
    FARTHEST_BOX = "farthest_box"


@dataclass(frozen=True)
class PackParams:
    """Per-shoe-type parameters of the packing tree and its skills (keys of a tree file's ``params``).

    ``use_contact``: second top shoe placed by contact with the box edge (paper's contact method);
    False (``--no-contact``) topples every top shoe to its side instead. ``contact_offset_m``: offset
    of the shoe midline from the box edge for the contact drop. ``grip_pressure``: 0..1 of supply.
    ``speed_scale``: (0, 1] of the robot's limits. ``reorient_shoe``: which shoe to reorient/place
    first when either would do. ``preferred_side``: visible side a free push/topple aims for.
    Retry limits bound the closed loop: one step may be retried ``max_retries_per_step`` times,
    a pair ``max_retries_per_pair`` times, and at most ``max_steps_per_pair`` skills run per pair.
    ``side_topple``: which side -> top rotation topple_side commands (:class:`skills.params.SideRotation`:
    ``auto`` by the perceived section, ``paper``, ``slender``); optional in a tree file (see OPTIONAL).
    ``first_by_contact``: with the contact method, a top shoe goes first into the empty box by a contact
    drop over wall B instead of being toppled (optional, default false; the closed loop turns it on
    for the pair after failed top -> side topples, ``behaviours.decisions.FIRST_BY_CONTACT_AFTER``).
    """

    use_contact: bool
    contact_offset_m: float
    grip_pressure: float
    speed_scale: float
    reorient_shoe: ReorientChoice
    preferred_side: VisibleSide
    max_retries_per_step: int
    max_retries_per_pair: int
    max_steps_per_pair: int
    max_perception_failures: int
    side_topple: SideRotation = SideRotation.AUTO
    first_by_contact: bool = False

    def __post_init__(self) -> None:
        for f in fields(self):
            problem = check_param(f.name, getattr(self, f.name))
            if problem:
                raise ValueError(f"{f.name}: {problem}")
        object.__setattr__(self, "reorient_shoe", ReorientChoice(self.reorient_shoe))
        object.__setattr__(self, "preferred_side", VisibleSide(self.preferred_side))
        object.__setattr__(self, "side_topple", SideRotation(self.side_topple))

    def replace(self, **changes: Any) -> PackParams:
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        values.update(changes)
        return PackParams(**values)

    def to_json(self) -> dict[str, Any]:
        return {f.name: (str(v) if isinstance(v := getattr(self, f.name), StrEnum) else v) for f in fields(self)}


PARAM_KINDS: dict[str, tuple[type, ...] | tuple[str, ...]] = {
    "use_contact": (bool,),
    "contact_offset_m": (float,),
    "grip_pressure": (float,),
    "speed_scale": (float,),
    "reorient_shoe": tuple(c.value for c in ReorientChoice),
    "preferred_side": tuple(c.value for c in VisibleSide),
    "max_retries_per_step": (int,),
    "max_retries_per_pair": (int,),
    "max_steps_per_pair": (int,),
    "max_perception_failures": (int,),
    "side_topple": tuple(c.value for c in SideRotation),
    "first_by_contact": (bool,),
}
"""Type of each parameter: Python types, or the allowed strings of a choice."""

OPTIONAL: dict[str, Any] = {f.name: f.default for f in fields(PackParams) if f.default is not MISSING}
"""Parameters a tree file may leave out, with the value they then take (every other one is required)."""

_RANGES: dict[str, tuple[float, float]] = {
    "contact_offset_m": (0.0, 0.05), "grip_pressure": (0.05, 1.0), "speed_scale": (0.01, 1.0),
    "max_retries_per_step": (0, 20), "max_retries_per_pair": (0, 50), "max_steps_per_pair": (1, 100),
    "max_perception_failures": (0, 20),
}


def check_param(name: str, value: Any) -> str | None:
    """Why ``value`` is not valid for parameter ``name`` (None when it is)."""
    kinds = PARAM_KINDS.get(name)
    if kinds is None:
        return f"unknown parameter (known: {', '.join(PARAM_KINDS)})"
    if isinstance(kinds[0], str):
        if str(value) not in kinds:
            return f"expected one of {', '.join(kinds)}, got {value!r}"
        return None
    if kinds == (bool,):
        return None if isinstance(value, bool) else f"expected true or false, got {value!r}"
    if kinds == (int,):
        ok = isinstance(value, int) and not isinstance(value, bool)
    else:
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
    if not ok:
        return f"expected {'an integer' if kinds == (int,) else 'a number'}, got {value!r}"
    lo, hi = _RANGES.get(name, (float("-inf"), float("inf")))
    if not lo <= value <= hi:
        return f"{value} is outside {lo}..{hi}"
    return None


@dataclass(frozen=True)
class StepRecord:
    """One skill the tree ran: its name, the result value, the skill's message and the shoe it moved.

    ``result`` is what the skill says of its motion (``success``: it executed its plan); ``goal`` is what
    the next perception says of the step: ``achieved`` (the pair is closer to packed) or ``missed``
    (a retry), None until then or for a step that has none (the final go-home).
    """

    skill: str
    result: str
    message: str = ""
    shoe_state: str | None = None
    robot_time_s: float = 0.0
    goal: str | None = None

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"skill": self.skill, "result": self.result, "message": self.message,
                               "shoe_state": self.shoe_state}
        if self.goal is not None:
            out["goal"] = self.goal
        return out


@dataclass
class PendingStep:
    """A step that ran and awaits judgement at the next perception (how many steps were left before).

    ``skill``, ``xy`` and ``shoe_key`` (state and side, as ``ShoeView.key``) are the step's and its
    shoe's before it ran: what the judgement compares the shoe found there afterwards with. ``ran`` is
    False for a step its planner refused: it counts as a retry, but nothing moved, so it is no miss to
    learn from.
    """

    signature: str
    remaining_before: int
    skill: str = ""
    xy: tuple[float, float] | None = None
    shoe_key: str | None = None
    ran: bool = True


@dataclass(frozen=True)
class Miss:
    """A step of ``skill`` on the shoe at ``xy`` that missed its goal, and how (skills.retry.MissKind)."""

    skill: str
    xy: tuple[float, float]
    kind: MissKind


@dataclass
class PackProgress:
    """The running record of one pair; mutated only by the leaves that hold WRITE access to it."""

    steps: list[StepRecord] = field(default_factory=list)
    steps_when_assessed: int = 0
    """How many steps had run at the last assessment: none since means the tree tried no step for it."""
    toppling_count: int = 0
    retries: int = 0
    attempts: dict[str, int] = field(default_factory=dict)
    pending: PendingStep | None = None
    perception_failures: int = 0
    """Unusable perceptions in a row (reset by a usable one)."""
    perception_problems: list[str] = field(default_factory=list)
    """Every unusable perception of the pair, with its problems (a lost frame, a shoe not found)."""
    refused: dict[str, list[tuple[float, float]]] = field(default_factory=dict)
    """Per skill, the table positions where its planner refused (out of reach, no feasible motion)."""
    misses: list[Miss] = field(default_factory=list)
    """Every step of the pair that missed its goal, in order: what the next try changes (decisions.step_for)."""
    fallbacks: list[str] = field(default_factory=list)
    """Strategy changes made during the pair (e.g. leaving the contact method after repeated misses)."""
    give_up_reason: str | None = None
    halt_reason: str | None = None

    @property
    def failure(self) -> str | None:
        return self.halt_reason or self.give_up_reason


def install_services(*, params: PackParams, perception_source: Any, skills: Any, health: Any,
                     progress: PackProgress | None = None) -> PackProgress:
    """Write the parameters, the station's services and a fresh progress record to the blackboard.

    Called by whoever runs a packing tree (``cell run``, tests) before the first tick of a pair;
    returns the progress record so the caller can read the outcome.
    """
    client = py_trees.blackboard.Client(name="packing-runner", namespace=NAMESPACE)
    progress = progress if progress is not None else PackProgress()
    for key, value in ((PARAMS, params), (PERCEPTION_SOURCE, perception_source), (SKILLS, skills),
                       (HEALTH, health), (PROGRESS, progress), (PERCEPTION, None)):
        client.register_key(key=key, access=py_trees.common.Access.WRITE)
        client.set(key, value, overwrite=True)
    return progress
