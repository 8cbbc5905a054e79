"""The packing planner's decisions as pure functions (paper, "Packing task planner").

The tree's condition leaves call the predicates in :data:`PREDICATES`; its skill leaves ask
:func:`step_for` which shoe to move and how. :func:`decide` composes the same predicates in the
paper's order: it is the reference the tree files are checked against (tests enumerate every
situation), and it gives :func:`remaining_steps`, the progress measure the closed loop judges a
step by. Nothing here touches a device or the blackboard.

Why the side shoe's visible side does not matter for side+top with contact: the first shoe lies
with Z opposite the box Y, the second with X opposite the first and, after the contact drop, Z
along the box Y; then both shoes' Y axes point the same way, so a left and a right shoe show
opposite faces (inside+outside) whatever face the first one showed.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from behaviours.world_model import PackParams, ReorientChoice
from domain.perceived import KEYPOINT_NAMES, PerceivedShoe, Perception
from domain.scene import ShoeState, VisibleSide
from skills import registry
from skills.registry import Selection, SideAfter

PUSH = registry.PUSH
TOPPLE_SIDE = registry.TOPPLE_SIDE
TOPPLE_TOP = registry.TOPPLE_TOP
PLACE_FIRST = registry.PLACE_FIRST
PLACE_SECOND = registry.PLACE_SECOND
CONTACT_PLACE = registry.CONTACT_PLACE
GO_HOME = registry.GO_HOME
SKILLS: tuple[str, ...] = registry.names()
"""Registered skill names (skills.registry.SKILLS, in its order): what a tree's skill leaf may name."""
TOPPLING_SKILLS = frozenset(n for n, s in registry.SKILLS.items() if s.toppling)
SHOE_SKILLS = frozenset(n for n, s in registry.SKILLS.items() if s.selection is not Selection.NONE)


@dataclass(frozen=True)
class ShoeView:
    """One perceived shoe as the planner sees it: state, visible side, where, how far from the box."""

    state: ShoeState
    visible_side: VisibleSide | None = None
    in_box: bool = False
    index: int = 0
    box_distance: float = 0.0
    xy: tuple[float, float] = (0.0, 0.0)
    outward: tuple[float, float] | None = None
    """Unit direction on the table from its inside keypoint to its outside one (None if unknown)."""

    @property
    def key(self) -> str:
        return str(self.state) if self.state is not ShoeState.SIDE else f"side-{self.visible_side}"


@dataclass(frozen=True)
class Situation:
    """The pair as perceived: shoes on the table and shoes already in the box."""

    table: tuple[ShoeView, ...] = ()
    box: tuple[ShoeView, ...] = ()

    @property
    def shoes(self) -> tuple[ShoeView, ...]:
        return self.box + self.table


@dataclass(frozen=True)
class Step:
    """The next skill: which shoe (a table shoe) and, for a topple or push, the side to end up visible."""

    skill: str
    shoe: ShoeView | None
    want_visible: VisibleSide | None = None

    @property
    def toppling(self) -> bool:
        """A topple or push: counts in the paper's toppling count."""
        return self.skill in TOPPLING_SKILLS

    @property
    def signature(self) -> str:
        """Identifies "the same step again" for per-step retry limits."""
        shoe = "-" if self.shoe is None else self.shoe.key
        return f"{self.skill}({shoe}{'' if self.want_visible is None else '->' + str(self.want_visible)})"


class NoStep(LookupError):
    """A skill was asked for in a situation where it does not apply (a tree/condition mismatch)."""


def situation_from(perception: Perception) -> Situation:
    """The planner's view of a perception (shoe indices refer to ``perception.shoes``/``shoes_in_box``)."""
    center = None if perception.box is None else np.asarray(perception.box.center)[:2]

    def view(i: int, shoe: PerceivedShoe, in_box: bool) -> ShoeView:
        pos = np.asarray(shoe.position)[:2]
        dist = 0.0 if center is None else float(np.linalg.norm(pos - center))
        return ShoeView(ShoeState(shoe.state), shoe.visible_side, in_box, i, dist,
                        (float(pos[0]), float(pos[1])), _outward(shoe))

    return Situation(tuple(view(i, s, False) for i, s in enumerate(perception.shoes)),
                     tuple(view(i, s, True) for i, s in enumerate(perception.shoes_in_box)))


# ------------------------------------------------------------------------------------------ predicates


def pair_seen(sit: Situation) -> bool:
    return len(sit.shoes) == 2


def combination(sit: Situation) -> str | None:
    """The pair's combination name (domain.scene.COMBINATIONS), wherever the shoes lie; None without a pair."""
    if not pair_seen(sit):
        return None
    a, b = sorted(sit.shoes, key=lambda s: ("top", "side", "bottom").index(str(s.state)))
    if a.state is ShoeState.SIDE and b.state is ShoeState.SIDE:
        return "side+side-io" if pairing_inside_outside(a, b) else "side+side-same"
    return f"{a.state}+{b.state}"


def pairing_inside_outside(a: ShoeView, b: ShoeView) -> bool:
    """Eqs. 6-7: both on their side, one showing the inside, the other the outside."""
    return (a.state is ShoeState.SIDE and b.state is ShoeState.SIDE and a.visible_side is not None
            and b.visible_side is not None and a.visible_side is not b.visible_side)


def box_valid(sit: Situation) -> bool:
    """The box holds nothing, or one shoe on its side (a valid first shoe)."""
    return len(sit.box) == 0 or (len(sit.box) == 1 and sit.box[0].state is ShoeState.SIDE)


def is_packed(sit: Situation) -> bool:
    return len(sit.box) == 2 and not sit.table and pairing_inside_outside(*sit.box)


def is_placeable(sit: Situation, params: PackParams) -> bool:
    """side+side with inside+outside, or (with the contact method) side+top."""
    combo = combination(sit)
    return box_valid(sit) and (combo == "side+side-io" or (params.use_contact and combo == "top+side"))


def _table_has(sit: Situation, state: ShoeState) -> bool:
    return any(s.state is state for s in sit.table)


PREDICATES: dict[str, Callable[[Situation, PackParams], bool]] = {
    "pair_seen": lambda s, p: pair_seen(s),
    "pair_packed": lambda s, p: is_packed(s),
    "box_empty": lambda s, p: pair_seen(s) and not s.box,
    "first_shoe_in_box": lambda s, p: pair_seen(s) and len(s.box) == 1 and box_valid(s),
    "pair_placeable": lambda s, p: pair_seen(s) and is_placeable(s, p),
    "pairing_inside_outside": lambda s, p: pair_seen(s) and pairing_inside_outside(*s.shoes),
    "contact_allowed": lambda s, p: p.use_contact,
    "contact_not_allowed": lambda s, p: not p.use_contact,
    "table_shoe_top": lambda s, p: len(s.table) == 1 and s.table[0].state is ShoeState.TOP,
    "has_bottom_shoe": lambda s, p: pair_seen(s) and box_valid(s) and _table_has(s, ShoeState.BOTTOM),
    "both_top": lambda s, p: box_valid(s) and combination(s) == "top+top",
    "top_and_side": lambda s, p: (box_valid(s) and combination(s) == "top+side"
                                  and _table_has(s, ShoeState.TOP)),
    "same_side_pair": lambda s, p: (box_valid(s) and combination(s) == "side+side-same"
                                    and _table_has(s, ShoeState.SIDE)),
}
"""Conditions a tree file may name (``condition: {check: NAME}``)."""


# ---------------------------------------------------------------------------------------------- steps


REFUSED_RADIUS_M = 0.03
"""A shoe within this distance of where a planner refused a skill counts as the same shoe, same place."""


def _pick(candidates: list[ShoeView], params: PackParams,
          refused: tuple[tuple[float, float], ...] = ()) -> ShoeView:
    """The shoe to act on: by ``reorient_shoe``, but after any shoe the planner refused where it lies now.

    When either shoe would do (top+top, side+side-same) and one is out of reach for the skill, the
    other is tried instead of asking the planner for the same impossible motion again.
    """
    if not candidates:
        raise NoStep("no shoe in the state this skill needs")
    far = params.reorient_shoe is ReorientChoice.FARTHEST_BOX

    def was_refused(s: ShoeView) -> bool:
        return any(np.hypot(s.xy[0] - x, s.xy[1] - y) < REFUSED_RADIUS_M for x, y in refused)

    return sorted(candidates, key=lambda s: (was_refused(s), -s.box_distance if far else s.box_distance,
                                             s.index))[0]


def _partner(sit: Situation, shoe: ShoeView) -> ShoeView | None:
    others = [s for s in sit.shoes if s is not shoe]
    return others[0] if len(others) == 1 else None


def _side_to_pair_with(sit: Situation, shoe: ShoeView, params: PackParams) -> VisibleSide:
    """The visible side ``shoe`` must end with: opposite its partner's when the partner lies on its side;
    otherwise the one that rolls it away from its partner (:func:`_rolling_away`)."""
    partner = _partner(sit, shoe)
    if partner is not None and partner.state is ShoeState.SIDE and partner.visible_side is not None:
        return partner.visible_side.opposite()
    return _rolling_away(shoe, partner, params.preferred_side)


ROLL_AWAY_COS = 0.3
"""Below this (|cos| of the roll against the line to the partner) either way is as good: keep the preferred side."""


def _rolling_away(shoe: ShoeView, partner: ShoeView | None, preferred: VisibleSide) -> VisibleSide:
    """The side to end visible when either will do: the one whose push or topple rolls the shoe away from
    its partner. A push or topple rolls the shoe towards the face that lands on the table, the opposite
    of the side left visible; rolled towards its partner a shoe can come to rest against or on it, one
    blob to the camera, with no way to part them."""
    if partner is None or shoe.outward is None:
        return preferred
    to_partner = np.array(partner.xy) - np.array(shoe.xy)
    norm = float(np.linalg.norm(to_partner))
    if norm < 1e-6:
        return preferred
    # leaving OUTSIDE visible rolls towards the inside face: along -outward
    cos_outside = float(-np.array(shoe.outward) @ to_partner) / norm
    if abs(cos_outside) < ROLL_AWAY_COS:
        return preferred
    return VisibleSide.INSIDE if cos_outside > 0 else VisibleSide.OUTSIDE


def _outward(shoe: PerceivedShoe) -> tuple[float, float] | None:
    keypoints = shoe.keypoints
    kp = np.asarray(keypoints, float)
    d = kp[KEYPOINT_NAMES.index("outside"), :2] - kp[KEYPOINT_NAMES.index("inside"), :2]
    norm = float(np.linalg.norm(d))
    return (float(d[0] / norm), float(d[1] / norm)) if norm > 1e-6 and np.all(np.isfinite(d)) else None


def step_for(skill: str, sit: Situation, params: PackParams,
             refused: tuple[tuple[float, float], ...] = ()) -> Step:
    """Which shoe ``skill`` acts on now and with what goal; raises :class:`NoStep` if it does not apply.

    Read from the skill's registry record (:class:`skills.registry.Selection`, its ``state`` and
    ``outcome.side``). ``refused``: table positions (x, y) where a planner already refused this skill
    in this pair.
    """
    spec = registry.SKILLS.get(skill)
    if spec is None:
        raise NoStep(f"unknown skill {skill!r}")
    if spec.selection is Selection.NONE:
        return Step(skill, None)
    table = list(sit.table)
    if spec.selection is Selection.LAST_INTO_BOX:
        if len(sit.box) != 1 or len(table) != 1:
            raise NoStep(f"{skill} needs one shoe in the box and one on the table")
        if table[0].state is not spec.state:
            raise NoStep(f"{skill} needs the table shoe in the {spec.state} state, it is {table[0].state}")
        shoe = table[0]
    else:
        if spec.selection is Selection.FIRST_INTO_BOX and sit.box:
            raise NoStep("the box already holds a shoe")
        shoe = _pick([s for s in table if s.state is spec.state], params, refused)
    want = _side_to_pair_with(sit, shoe, params) if spec.outcome.side is SideAfter.CHOSEN else None
    return Step(skill, shoe, want)


def decide(sit: Situation, params: PackParams) -> Step | None:
    """The next step in the paper's order; None when packed or when no step applies."""
    p = PREDICATES
    if not p["pair_seen"](sit, params) or is_packed(sit):
        return None
    order: tuple[tuple[tuple[str, ...], str], ...] = (
        (("box_empty", "pair_placeable"), PLACE_FIRST),
        (("first_shoe_in_box", "pairing_inside_outside"), PLACE_SECOND),
        (("first_shoe_in_box", "contact_allowed", "table_shoe_top"), CONTACT_PLACE),
        (("has_bottom_shoe",), PUSH),
        (("both_top",), TOPPLE_TOP),
        (("contact_not_allowed", "top_and_side"), TOPPLE_TOP),
        (("same_side_pair",), TOPPLE_SIDE),
    )
    for checks, skill in order:
        if all(p[c](sit, params) for c in checks):
            return step_for(skill, sit, params)
    return None


def explain(sit: Situation, params: PackParams) -> str:
    """Why no step applies (the reason a pair that cannot be packed reports)."""
    if not pair_seen(sit):
        return f"expected a pair of shoes, perceived {len(sit.table)} on the table and {len(sit.box)} in the box"
    if is_packed(sit):
        return "the pair is packed"
    if not box_valid(sit):
        box = ", ".join(s.key for s in sit.box)
        return f"the box holds {box}: a shoe in the box cannot be reoriented; it needs a hand"
    return f"no step applies to {combination(sit)} ({'with' if params.use_contact else 'without'} contact)"


def ideal_outcome(sit: Situation, step: Step) -> Situation:
    """The situation a step leaves when it does exactly what it is for (its registry record's ``outcome``)."""
    shoe = step.shoe
    if shoe is None:
        return sit
    outcome = registry.SKILLS[step.skill].outcome
    side = {SideAfter.CHOSEN: step.want_visible, SideAfter.NONE: None, SideAfter.KEPT: shoe.visible_side,
            SideAfter.OPPOSITE_FIRST: _opposite_of_first(sit)}[outcome.side]
    after = replace(shoe, state=outcome.state or shoe.state, visible_side=side, in_box=outcome.in_box)
    rest = tuple(s for s in sit.table if s is not shoe)
    return Situation(rest, sit.box + (after,)) if outcome.in_box else Situation(rest + (after,), sit.box)


def _opposite_of_first(sit: Situation) -> VisibleSide | None:
    first = sit.box[0].visible_side if sit.box else None
    return None if first is None else first.opposite()


UNREACHABLE = 1_000


def plan_path(sit: Situation, params: PackParams, limit: int = 12) -> list[Step] | None:
    """The shortest path of steps to packed from ``sit`` if every step works; None when stuck."""
    path: list[Step] = []
    while not is_packed(sit):
        step = decide(sit, params)
        if step is None or len(path) >= limit:
            return None
        path.append(step)
        sit = ideal_outcome(sit, step)
    return path


def remaining_steps(sit: Situation, params: PackParams) -> int:
    """Steps left to packed along the ideal path (:data:`UNREACHABLE` when stuck)."""
    path = plan_path(sit, params)
    return UNREACHABLE if path is None else len(path)


def toppling_count(sit: Situation, params: PackParams) -> int | None:
    """Topples (pushes included) on the ideal path: the paper's toppling count for this situation."""
    path = plan_path(sit, params)
    return None if path is None else sum(1 for s in path if s.toppling)
