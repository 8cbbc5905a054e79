"""The one registry of skills: one :class:`SkillSpec` per skill, read by everything that names a skill.

A tree file names skills by these keys (``skill: {skill: place_first}``) and the tree loader accepts
exactly them; the packing decisions (:mod:`behaviours.decisions`) select a step's shoe and predict
its ideal outcome from a record's ``selection`` and ``outcome``; the station's skill backend
(:mod:`cell.station`) builds the planner's parameters from the tree's (``tree_params``) and calls
``plan``; the runtime prints a record's ``stage``, fault injection picks a skill by its ``kind``.
Adding a skill is its planner plus one entry in :data:`SKILLS` (docs/skills.md, "Adding a skill").

Nothing here decides anything about a particular situation: a record is data, the behaviours layer
interprets it (this layer never imports behaviours).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any, Generic, TypeVar

import numpy as np
from numpy.typing import NDArray

from domain.perceived import PerceivedShoe
from domain.scene import ShoeState, VisibleSide
from skills.contact_place import plan_contact_place, plan_contact_place_first
from skills.home import HomeParams, plan_go_home
from skills.params import ContactPlaceParams, PickPlaceParams, PushParams, ToppleParams
from skills.place import plan_place_first, plan_place_second
from skills.plan import MotionPlan, SkillContext
from skills.push import plan_push
from skills.results import precondition
from skills.retry import Retry
from skills.take_out import TakeOutParams, plan_separate, plan_take_out
from skills.topple import plan_topple_side, plan_topple_top


class Stage(StrEnum):
    """Stage of the paper's packing planner a skill belongs to (what a person reads in the progress)."""

    PRE_PLACEMENT = "pre-placement"
    PLACEMENT = "placement"
    RECOVERY = "recovery"
    FINISH = "finish"


class Kind(StrEnum):
    """What a skill does to a shoe: turn it over on the table, put it into the box, take it out, move it elsewhere
    on the table as it lay, or nothing (a move)."""

    REORIENTATION = "reorientation"
    PLACEMENT = "placement"
    RETRIEVAL = "retrieval"
    RELOCATION = "relocation"
    MOVE = "move"


class Selection(StrEnum):
    """Which shoe a step of the skill acts on.

    ``none``: no shoe (go_home). ``table_shoe``: a table shoe in the skill's ``state``, chosen by the
    tree's ``reorient_shoe`` when either would do (a reorientation). ``first_into_box``: the same, and
    only while the box is empty. ``last_into_box``: the one table shoe, while the box holds the other;
    it must be in ``state``, and its planner gets the first shoe's X axis. ``misplaced_in_box``: a
    shoe in the box that the pair cannot keep there (any state: ``state`` is None), while the box
    holds one. ``crowded_table_shoe``: a table shoe that touches the other one, or whose roll the pairing
    forces would land it on the other or against the box (any state).
    """

    NONE = "none"
    TABLE_SHOE = "table_shoe"
    FIRST_INTO_BOX = "first_into_box"
    LAST_INTO_BOX = "last_into_box"
    MISPLACED_IN_BOX = "misplaced_in_box"
    CROWDED_TABLE_SHOE = "crowded_table_shoe"


class SideAfter(StrEnum):
    """Which side of the shoe is visible after the skill did exactly what it is for.

    ``chosen``: the side the step aims for (the decisions choose it to pair with the other shoe; the
    planner gets it as ``want_visible``). ``none``: no side shows (top state). ``kept``: the side it
    showed before. ``opposite_first``: the one opposite the first shoe's in the box (a contact drop).
    """

    CHOSEN = "chosen"
    NONE = "none"
    KEPT = "kept"
    OPPOSITE_FIRST = "opposite_first"


@dataclass(frozen=True)
class Outcome:
    """What a step leaves when it works: the shoe's state and visible side, and whether it is in the box."""

    state: ShoeState | None
    side: SideAfter
    in_box: bool = False


@dataclass(frozen=True)
class SkillRequest:
    """What a planner is called with besides its context and parameters (the step, as perceived now).

    ``shoe``: the perceived shoe the step acts on (None for a skill without one); ``want_visible``:
    the side to end visible (``SideAfter.CHOSEN`` skills); ``first_x_axis``: the X axis of the shoe
    already in the box (``Selection.LAST_INTO_BOX`` skills); ``retry``: which retry of the skill this
    is and how its last try missed (None: the first try), which push, the topples, the contact drops and
    the side placements change their motion by (skills.retry).
    """

    shoe: PerceivedShoe | None = None
    want_visible: VisibleSide | None = None
    first_x_axis: NDArray[np.float64] | None = None
    retry: Retry | None = None

    def the_shoe(self, skill: str) -> PerceivedShoe:
        """The shoe, or a precondition failure naming ``skill`` when there is none."""
        if self.shoe is None:
            raise precondition(f"{skill}: no shoe was given to act on")
        return self.shoe

    def the_first_x_axis(self, skill: str) -> NDArray[np.float64]:
        """The first shoe's X axis, or a precondition failure naming ``skill`` when it is unknown."""
        if self.first_x_axis is None:
            raise precondition(f"{skill}: no first shoe perceived in the box")
        return self.first_x_axis

    def the_side(self, skill: str) -> VisibleSide:
        """The side to end visible, or a precondition failure naming ``skill`` when none was chosen."""
        if self.want_visible is None:
            raise precondition(f"{skill}: no visible side to aim for was given")
        return self.want_visible


P = TypeVar("P")


@dataclass(frozen=True)
class SkillSpec(Generic[P]):
    """One skill: its name, what it is, which shoe it acts on, what it leaves, how it is planned.

    ``tree_params`` maps a tree parameter (a field of ``behaviours.world_model.PackParams``) to the
    field of ``params_type`` it sets; every other field keeps the planner's default.
    ``closes_into_tip``: the fingers close into a compact tip to push or tip the shoe (nothing is
    gripped, so the tree's grip pressure does not apply); ``grasps``: the skill carries the shoe.
    """

    name: str
    stage: Stage
    kind: Kind
    selection: Selection
    state: ShoeState | None
    """The state of the shoe the skill acts on (None: no shoe)."""
    outcome: Outcome
    params_type: type[P]
    plan: Callable[[SkillContext, SkillRequest, P], MotionPlan]
    tree_params: Mapping[str, str] = field(default_factory=dict)
    grasps: bool = False
    closes_into_tip: bool = False
    summary: str = ""

    @property
    def toppling(self) -> bool:
        """Counts as a topple (a push included) in the paper's toppling count."""
        return self.kind is Kind.REORIENTATION

    def params_from(self, tree: Mapping[str, Any]) -> P:
        """The planner's parameters from a tree's (``tree``: parameter name -> value, e.g. ``asdict(PackParams)``).

        Raises KeyError naming a tree parameter this record maps that ``tree`` lacks.
        """
        return self.params_type(**{field_: tree[name] for name, field_ in self.tree_params.items()})

    def describe(self) -> str:
        """One line for a person: stage, kind, the shoe it takes and what it leaves."""
        before = ("a shoe in the box" if self.selection is Selection.MISPLACED_IN_BOX else
                  "no shoe" if self.state is None else f"{self.state} shoe")
        after = "" if self.outcome.state is None else f" -> {self.outcome.state}"
        where = " in the box" if self.outcome.in_box else ""
        return f"{self.name}: {self.stage}, {self.kind} ({before}{after}{where}); {self.summary}".rstrip("; ")


def _push(ctx: SkillContext, req: SkillRequest, params: PushParams) -> MotionPlan:
    return plan_push(ctx, req.the_shoe(PUSH), req.the_side(PUSH), params, retry=req.retry)


def _topple_side(ctx: SkillContext, req: SkillRequest, params: ToppleParams) -> MotionPlan:
    return plan_topple_side(ctx, req.the_shoe(TOPPLE_SIDE), params=params, retry=req.retry)


def _topple_top(ctx: SkillContext, req: SkillRequest, params: ToppleParams) -> MotionPlan:
    return plan_topple_top(ctx, req.the_shoe(TOPPLE_TOP), req.the_side(TOPPLE_TOP), params=params, retry=req.retry)


def _place_first(ctx: SkillContext, req: SkillRequest, params: PickPlaceParams) -> MotionPlan:
    return plan_place_first(ctx, req.the_shoe(PLACE_FIRST), params, retry=req.retry)


def _place_second(ctx: SkillContext, req: SkillRequest, params: PickPlaceParams) -> MotionPlan:
    return plan_place_second(ctx, req.the_shoe(PLACE_SECOND), req.the_first_x_axis(PLACE_SECOND), params,
                             retry=req.retry)


def _contact_place(ctx: SkillContext, req: SkillRequest, params: ContactPlaceParams) -> MotionPlan:
    return plan_contact_place(ctx, req.the_shoe(CONTACT_PLACE), req.the_first_x_axis(CONTACT_PLACE), params=params,
                              retry=req.retry)


def _contact_place_first(ctx: SkillContext, req: SkillRequest, params: ContactPlaceParams) -> MotionPlan:
    return plan_contact_place_first(ctx, req.the_shoe(CONTACT_PLACE_FIRST), req.the_side(CONTACT_PLACE_FIRST),
                                    params=params, retry=req.retry)


def _take_out(ctx: SkillContext, req: SkillRequest, params: TakeOutParams) -> MotionPlan:
    return plan_take_out(ctx, req.the_shoe(TAKE_OUT), params)


def _separate(ctx: SkillContext, req: SkillRequest, params: TakeOutParams) -> MotionPlan:
    return plan_separate(ctx, req.the_shoe(SEPARATE), params, retry=req.retry)


def _go_home(ctx: SkillContext, req: SkillRequest, params: HomeParams) -> MotionPlan:
    return plan_go_home(ctx, params)


PUSH = "push"
TOPPLE_SIDE = "topple_side"
TOPPLE_TOP = "topple_top"
PLACE_FIRST = "place_first"
PLACE_SECOND = "place_second"
CONTACT_PLACE = "contact_place"
CONTACT_PLACE_FIRST = "contact_place_first"
TAKE_OUT = "take_out"
SEPARATE = "separate"
GO_HOME = "go_home"

_SPEED = {"speed_scale": "speed_scale"}
_GRASP = {**_SPEED, "grip_pressure": "grip_pressure"}

_SPECS: tuple[SkillSpec[Any], ...] = (
    SkillSpec(PUSH, Stage.PRE_PLACEMENT, Kind.REORIENTATION, Selection.TABLE_SHOE, ShoeState.BOTTOM,
              Outcome(ShoeState.SIDE, SideAfter.CHOSEN), PushParams, _push, _SPEED, closes_into_tip=True,
              summary="sweep the fingertips across a sole-up shoe"),
    SkillSpec(TOPPLE_SIDE, Stage.PRE_PLACEMENT, Kind.REORIENTATION, Selection.TABLE_SHOE, ShoeState.SIDE,
              Outcome(ShoeState.TOP, SideAfter.NONE), ToppleParams, _topple_side,
              {**_SPEED, "side_topple": "side_rotation"}, closes_into_tip=True,
              summary="gripper rotation, eqs. 9-10s"),
    SkillSpec(TOPPLE_TOP, Stage.PRE_PLACEMENT, Kind.REORIENTATION, Selection.TABLE_SHOE, ShoeState.TOP,
              Outcome(ShoeState.SIDE, SideAfter.CHOSEN), ToppleParams, _topple_top, _SPEED, closes_into_tip=True,
              summary="gripper rotation, eqs. 11-12s"),
    SkillSpec(PLACE_FIRST, Stage.PLACEMENT, Kind.PLACEMENT, Selection.FIRST_INTO_BOX, ShoeState.SIDE,
              Outcome(ShoeState.SIDE, SideAfter.KEPT, in_box=True), PickPlaceParams, _place_first, _GRASP,
              grasps=True, summary="trisection point near P_B, Z = -Y_box"),
    SkillSpec(PLACE_SECOND, Stage.PLACEMENT, Kind.PLACEMENT, Selection.LAST_INTO_BOX, ShoeState.SIDE,
              Outcome(ShoeState.SIDE, SideAfter.KEPT, in_box=True), PickPlaceParams, _place_second, _GRASP,
              grasps=True, summary="trisection point near P_C, X opposite the first shoe's"),
    SkillSpec(CONTACT_PLACE, Stage.PLACEMENT, Kind.PLACEMENT, Selection.LAST_INTO_BOX, ShoeState.TOP,
              Outcome(ShoeState.SIDE, SideAfter.OPPOSITE_FIRST, in_box=True), ContactPlaceParams, _contact_place,
              {**_GRASP, "contact_offset_m": "offset_m"}, grasps=True,
              summary="drop over the rim near P_C, turned by contact and gravity"),
    SkillSpec(CONTACT_PLACE_FIRST, Stage.PLACEMENT, Kind.PLACEMENT, Selection.FIRST_INTO_BOX, ShoeState.TOP,
              Outcome(ShoeState.SIDE, SideAfter.CHOSEN, in_box=True), ContactPlaceParams, _contact_place_first,
              {**_GRASP, "contact_offset_m": "offset_m"}, grasps=True,
              summary="drop a top shoe over the rim near P_B into the empty box (after failed top topples)"),
    SkillSpec(TAKE_OUT, Stage.RECOVERY, Kind.RETRIEVAL, Selection.MISPLACED_IN_BOX, None,
              Outcome(None, SideAfter.KEPT), TakeOutParams, _take_out, _GRASP, grasps=True,
              summary="lift a misplaced shoe out of the box onto free table, as it lay"),
    SkillSpec(SEPARATE, Stage.PRE_PLACEMENT, Kind.RELOCATION, Selection.CROWDED_TABLE_SHOE, None,
              Outcome(None, SideAfter.KEPT), TakeOutParams, _separate, _GRASP, grasps=True,
              summary="lift a shoe off the shoe it touches (or out of its roll's way) onto free table, as it lay"),
    SkillSpec(GO_HOME, Stage.FINISH, Kind.MOVE, Selection.NONE, None, Outcome(None, SideAfter.NONE), HomeParams,
              _go_home, _SPEED, summary="the arm back to its home configuration"),
)

SKILLS: Mapping[str, SkillSpec[Any]] = {spec.name: spec for spec in _SPECS}
"""Every skill by name, in the order they are documented and listed."""


def skill(name: str) -> SkillSpec[Any]:
    """The skill called ``name``; raises KeyError listing the known names."""
    try:
        return SKILLS[name]
    except KeyError:
        raise KeyError(f"unknown skill {name!r}; known: {', '.join(SKILLS)}") from None


def names(kind: Kind | None = None) -> tuple[str, ...]:
    """The names of every skill (or of those of ``kind``), in registry order."""
    return tuple(n for n, s in SKILLS.items() if kind is None or s.kind is kind)
