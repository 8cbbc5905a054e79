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

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from behaviours import room
from behaviours.world_model import Miss, PackParams, PendingStep, ReorientChoice
from domain.perceived import KEYPOINT_NAMES, PerceivedShoe, Perception
from domain.scene import ShoeState, VisibleSide
from skills import registry
from skills.geometry import side_state_z
from skills.registry import Kind, Selection, SideAfter
from skills.results import SkillPlanningError
from skills.retry import MissKind, Retry

PUSH = registry.PUSH
TOPPLE_SIDE = registry.TOPPLE_SIDE
TOPPLE_TOP = registry.TOPPLE_TOP
PLACE_FIRST = registry.PLACE_FIRST
PLACE_SECOND = registry.PLACE_SECOND
CONTACT_PLACE = registry.CONTACT_PLACE
CONTACT_PLACE_FIRST = registry.CONTACT_PLACE_FIRST
TAKE_OUT = registry.TAKE_OUT
SEPARATE = registry.SEPARATE
GO_HOME = registry.GO_HOME
SKILLS: tuple[str, ...] = registry.names()
"""Registered skill names (skills.registry.SKILLS, in its order): what a tree's skill leaf may name."""
TOPPLING_SKILLS = frozenset(n for n, s in registry.SKILLS.items() if s.toppling)
RELOCATING_SKILLS = frozenset(n for n, s in registry.SKILLS.items() if s.kind is Kind.RELOCATION)
"""Skills that move a shoe elsewhere on the table as it lay: their goal is room to work (:func:`crowded`)."""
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
    from_first_spot: float = 0.0
    """For a shoe in the box: how far it lies from P_B, the end of the box the first shoe is placed at."""
    sole_to_c: bool = False
    """For a side shoe in the box: it lies with its sole towards wall C, as only the second shoe does (the
    first lies with its sole to wall B, Z = -Y_box); alone in the box it leaves no way to place a second."""
    heading: tuple[float, float] | None = None
    """Unit direction on the table from its heel to its toe (its X axis; None if unknown)."""
    touching: bool = False
    """For a table shoe: its footprint comes within behaviours.room.TOUCHING_GAP_M of the other table shoe's."""
    roll_blocked: bool = False
    """For a sole-up table shoe whose partner lies on its side: the push the pairing calls for (ending with the
    side opposite the partner's) would roll it onto its partner or against the box."""

    @property
    def crowded(self) -> bool:
        """It must be moved to free table before anything else is done with it (touching, or its roll blocked)."""
        return self.touching or self.roll_blocked

    @property
    def key(self) -> str:
        return str(self.state) if self.state is not ShoeState.SIDE else f"side-{self.visible_side}"


@dataclass(frozen=True)
class Situation:
    """The pair as perceived: shoes on the table and shoes already in the box (and where the box stands)."""

    table: tuple[ShoeView, ...] = ()
    box: tuple[ShoeView, ...] = ()
    box_footprint: room.BoxFootprint | None = None

    @property
    def shoes(self) -> tuple[ShoeView, ...]:
        return self.box + self.table


@dataclass(frozen=True)
class Step:
    """The next skill: which shoe (a table shoe; for take_out a box shoe) and, for a topple or push, the side
    to end up visible."""

    skill: str
    shoe: ShoeView | None
    want_visible: VisibleSide | None = None
    retry: Retry | None = None
    """Which retry of the skill this is and how its last try missed (None: its first try this pair)."""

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
    p_b = None if perception.box is None else np.asarray(perception.box.p_b)[:2]

    def view(i: int, shoe: PerceivedShoe, in_box: bool) -> ShoeView:
        pos = np.asarray(shoe.position)[:2]
        dist = 0.0 if center is None else float(np.linalg.norm(pos - center))
        from_p_b = 0.0 if p_b is None or not in_box else float(np.linalg.norm(pos - p_b))
        heading = (float(np.cos(shoe.yaw)), float(np.sin(shoe.yaw))) if np.isfinite(shoe.yaw) else None
        return ShoeView(ShoeState(shoe.state), shoe.visible_side, in_box, i, dist,
                        (float(pos[0]), float(pos[1])), _outward(shoe), from_p_b,
                        in_box and _sole_to_c(shoe, perception), heading)

    touching = len(perception.shoes) == 2 and room.footprints_touch(*perception.shoes)
    sit = Situation(tuple(replace(view(i, s, False), touching=touching) for i, s in enumerate(perception.shoes)),
                    tuple(view(i, s, True) for i, s in enumerate(perception.shoes_in_box)),
                    room.box_footprint(perception.box))
    return replace(sit, table=tuple(replace(s, roll_blocked=_roll_blocked(sit, s)) for s in sit.table))


def _roll_blocked(sit: Situation, shoe: ShoeView) -> bool:
    """Whether the push the pairing forces on a sole-up ``shoe`` (:func:`_side_to_pair_with`) lands it where it must
    not be. Only a sole-up shoe: it is always pushed next, where a top shoe beside a side partner is placed by
    contact as it lies (counted for top shoes too, this had moved 45 of them on seeds 9800-9819 for nothing)."""
    partner = _partner(sit, shoe)
    if (shoe.state is not ShoeState.BOTTOM or shoe.outward is None or partner is None or partner.in_box
            or partner.state is not ShoeState.SIDE or partner.visible_side is None):
        return False
    landing = np.asarray(shoe.xy) + room.ROLL_M * room.roll_direction(shoe.outward, partner.visible_side.opposite())
    return room.clearance(landing, partner.xy, sit.box_footprint, area=False) < 0.0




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
    """The box holds nothing, or one shoe on its side with its sole to wall B (a valid first shoe)."""
    return len(sit.box) == 0 or (len(sit.box) == 1 and sit.box[0].state is ShoeState.SIDE
                                 and not sit.box[0].sole_to_c)


PACKED_HEADING_COS = -0.5
"""The two shoes of a packed pair lie head to toe: the cosine between their headings is below this (eq. 9)."""


def is_packed(sit: Situation) -> bool:
    """Two shoes in the box, none on the table, inside+outside (eqs. 6-7), and head to toe (eq. 9) where both
    headings are known: two shoes seen with one heading are no packed pair, whatever their sides read (the
    two halves of one blob that was not a pair had been confirmed packed)."""
    if len(sit.box) != 2 or sit.table or not pairing_inside_outside(*sit.box):
        return False
    a, b = (s.heading for s in sit.box)
    return a is None or b is None or float(np.dot(a, b)) < PACKED_HEADING_COS


def misplaced_in_box(sit: Situation) -> ShoeView | None:
    """The shoe the box cannot keep, to be taken out (None when the box is valid or the pair packed).

    A shoe not on its side first (no placement leaves one so); of two side shoes showing the same
    side, or lying with one heading (:func:`is_packed`), the one farther from P_B: the second shoe
    placed, which leaves the first where it belongs; a
    lone shoe lying the second shoe's way (its sole to wall C: a contact drop that knocked the first
    shoe out and stayed in).
    """
    if box_valid(sit) or is_packed(sit):
        return None
    return sorted(sit.box, key=lambda s: (s.state is ShoeState.SIDE, -s.from_first_spot, s.index))[0]


def is_placeable(sit: Situation, params: PackParams) -> bool:
    """side+side with inside+outside, or (with the contact method) side+top."""
    combo = combination(sit)
    return box_valid(sit) and (combo == "side+side-io" or (params.use_contact and combo == "top+side"))


def _table_has(sit: Situation, state: ShoeState) -> bool:
    return any(s.state is state for s in sit.table)


PREDICATES: dict[str, Callable[[Situation, PackParams], bool]] = {
    "pair_seen": lambda s, p: pair_seen(s),
    "pair_packed": lambda s, p: is_packed(s),
    "box_misplaced": lambda s, p: pair_seen(s) and misplaced_in_box(s) is not None,
    "needs_room": lambda s, p: pair_seen(s) and box_valid(s) and crowded(s),
    "box_empty": lambda s, p: pair_seen(s) and not s.box,
    "first_shoe_in_box": lambda s, p: pair_seen(s) and len(s.box) == 1 and box_valid(s),
    "pair_placeable": lambda s, p: pair_seen(s) and is_placeable(s, p),
    "pairing_inside_outside": lambda s, p: pair_seen(s) and pairing_inside_outside(*s.shoes),
    "contact_allowed": lambda s, p: p.use_contact,
    "contact_not_allowed": lambda s, p: not p.use_contact,
    "table_shoe_top": lambda s, p: len(s.table) == 1 and s.table[0].state is ShoeState.TOP,
    "first_by_contact": lambda s, p: p.use_contact and p.first_by_contact,
    "has_top_shoe": lambda s, p: pair_seen(s) and _table_has(s, ShoeState.TOP),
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
MISSED_RADIUS_M = 0.05
"""A shoe within this distance of where a step of a skill missed is the shoe it missed on (a miss that
left the shoe as it was leaves it there within the placement error)."""


def _near(shoe: ShoeView, places: Sequence[tuple[float, float]], radius: float) -> int:
    return sum(1 for x, y in places if np.hypot(shoe.xy[0] - x, shoe.xy[1] - y) < radius)


def _pick(candidates: list[ShoeView], params: PackParams, refused: tuple[tuple[float, float], ...] = (),
          missed: Sequence[tuple[float, float]] = ()) -> ShoeView:
    """The shoe to act on: by ``reorient_shoe``, but after any shoe the planner refused where it lies now,
    and after any shoe the skill already missed on there.

    When either would do (top+top, side+side-same), the other is tried instead of asking the planner
    for the same impossible motion again, or the same shoe for the same miss.
    """
    if not candidates:
        raise NoStep("no shoe in the state this skill needs")
    far = params.reorient_shoe is ReorientChoice.FARTHEST_BOX
    return sorted(candidates, key=lambda s: (_near(s, refused, REFUSED_RADIUS_M) > 0,
                                             _near(s, missed, MISSED_RADIUS_M),
                                             -s.box_distance if far else s.box_distance, s.index))[0]


def miss_kind(sit: Situation, pending: PendingStep) -> MissKind:
    """How the pending step missed: the shoe found where it acted lies as it did (UNCHANGED), or not (OVERDONE)."""
    if pending.xy is None:
        return MissKind.OVERDONE
    near = [s for s in sit.shoes if _near(s, (pending.xy,), MISSED_RADIUS_M)]
    return MissKind.UNCHANGED if any(s.key == pending.shoe_key for s in near) else MissKind.OVERDONE


def _partner(sit: Situation, shoe: ShoeView) -> ShoeView | None:
    others = [s for s in sit.shoes if s is not shoe]
    return others[0] if len(others) == 1 else None


STUCK_TRIES = 2
"""Tries of a skill that left a shoe as it was before a free choice of side turns the other way."""
NO_CONTACT_AFTER = 2
"""Missed contact drops over wall C in a pair after which the pair goes on without the contact method: a shoe
whose drop lands wrong twice (jammed on the rim, bounced back, turned the wrong way) does so again, and
taken out, toppled and dropped again it had used up the pair's steps (seeds 9700-9719: 7 pairs, all of one type)."""
FIRST_BY_CONTACT_AFTER = 2
"""Failed top -> side topples in a pair (missed or refused, either shoe) after which, with the contact method,
a top shoe goes first into the box by a contact drop over wall B (``PackParams.first_by_contact``)."""


def _side_to_pair_with(sit: Situation, shoe: ShoeView, params: PackParams, stuck: int = 0) -> VisibleSide:
    """The visible side ``shoe`` must end with: opposite its partner's when the partner lies on its side;
    otherwise the one that rolls it away from its partner (:func:`_rolling_away`), or, once ``stuck``
    tries of the skill left it as it was (STUCK_TRIES), the other way: a shoe that will not tip one way
    may tip the other."""
    partner = _partner(sit, shoe)
    if partner is not None and partner.state is ShoeState.SIDE and partner.visible_side is not None:
        return partner.visible_side.opposite()
    free = _rolling_clear(sit, shoe, partner) or _rolling_away(shoe, partner, params.preferred_side)
    return free.opposite() if stuck >= STUCK_TRIES else free


def _rolling_clear(sit: Situation, shoe: ShoeView, partner: ShoeView | None) -> VisibleSide | None:
    """The free side whose roll keeps the shoe clear of its partner, the box and the edge of the shoe area,
    when only one of the two does; None when both do (or neither is known better).

    A push or topple rolls the shoe about :data:`behaviours.room.ROLL_M` towards the face that lands: rolled against the
    box a shoe breaks the box's outline to the camera, rolled past the shoe area it leaves the view, and
    either ended pairs (seeds 9600-9619: 4 and 9 of 38 failures).
    """
    if shoe.outward is None:
        return None
    partner_xy = None if partner is None else partner.xy
    clearance = {side: room.clearance(np.asarray(shoe.xy) + room.ROLL_M * room.roll_direction(shoe.outward, side),
                                      partner_xy, sit.box_footprint)
                 for side in (VisibleSide.INSIDE, VisibleSide.OUTSIDE)}
    inside, outside = clearance[VisibleSide.INSIDE], clearance[VisibleSide.OUTSIDE]
    if min(inside, outside) >= 0.0 or abs(inside - outside) < 1e-3:
        return None
    return VisibleSide.INSIDE if inside > outside else VisibleSide.OUTSIDE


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


SOLE_TO_C_COS = 0.5
"""A box shoe's sole->upper direction this aligned with +Y_box or more lies with its sole to wall C."""


def _sole_to_c(shoe: PerceivedShoe, perception: Perception) -> bool:
    if shoe.state is not ShoeState.SIDE or perception.box is None:
        return False
    try:
        z = side_state_z(shoe)
    except SkillPlanningError:  # the topline is not visible: nothing to tell
        return False
    return float(z @ np.asarray(perception.box.y_axis, dtype=float)) > SOLE_TO_C_COS


def _outward(shoe: PerceivedShoe) -> tuple[float, float] | None:
    keypoints = shoe.keypoints
    kp = np.asarray(keypoints, float)
    d = kp[KEYPOINT_NAMES.index("outside"), :2] - kp[KEYPOINT_NAMES.index("inside"), :2]
    norm = float(np.linalg.norm(d))
    return (float(d[0] / norm), float(d[1] / norm)) if norm > 1e-6 and np.all(np.isfinite(d)) else None


def step_for(skill: str, sit: Situation, params: PackParams,
             refused: tuple[tuple[float, float], ...] = (), misses: Sequence[Miss] = ()) -> Step:
    """Which shoe ``skill`` acts on now, with what goal, and which retry it is; raises :class:`NoStep` if
    it does not apply.

    Read from the skill's registry record (:class:`skills.registry.Selection`, its ``state`` and
    ``outcome.side``). ``refused``: table positions (x, y) where a planner already refused this skill
    in this pair; ``misses``: the pair's missed steps so far. A retry is never the same step again:
    where either shoe would do the other goes first, a free side turns after STUCK_TRIES tries that
    left the shoe as it was, and ``Step.retry`` has the planner change its motion (skills.retry).
    """
    own = [m for m in misses if m.skill == skill]
    retry = Retry(len(own), own[-1].kind) if own else None
    spec = registry.SKILLS.get(skill)
    if spec is None:
        raise NoStep(f"unknown skill {skill!r}")
    if spec.selection is Selection.NONE:
        return Step(skill, None)
    if spec.selection is Selection.MISPLACED_IN_BOX:
        misplaced = misplaced_in_box(sit)
        if misplaced is None:
            raise NoStep(f"{skill} needs a shoe in the box that the pair cannot keep there")
        return Step(skill, misplaced, retry=retry)
    table = list(sit.table)
    if spec.selection is Selection.CROWDED_TABLE_SHOE:
        crowded = [s for s in table if s.roll_blocked] or [s for s in table if s.touching]
        if not crowded:
            raise NoStep(f"{skill} needs a table shoe that touches the other or whose roll is blocked")
        return Step(skill, _pick(crowded, params, refused, [m.xy for m in own]), retry=retry)
    if spec.selection is Selection.LAST_INTO_BOX:
        if len(sit.box) != 1 or len(table) != 1:
            raise NoStep(f"{skill} needs one shoe in the box and one on the table")
        if table[0].state is not spec.state:
            raise NoStep(f"{skill} needs the table shoe in the {spec.state} state, it is {table[0].state}")
        shoe = table[0]
    else:
        if spec.selection is Selection.FIRST_INTO_BOX and sit.box:
            raise NoStep("the box already holds a shoe")
        shoe = _pick([s for s in table if s.state is spec.state], params, refused, [m.xy for m in own])
    stuck = _near(shoe, [m.xy for m in own if m.kind is MissKind.UNCHANGED], MISSED_RADIUS_M)
    want = None
    if spec.outcome.side is SideAfter.CHOSEN:
        # into the empty box either side pairs (the second shoe shows the other): the tree's preferred one
        want = params.preferred_side if spec.outcome.in_box else _side_to_pair_with(sit, shoe, params, stuck)
    return Step(skill, shoe, want, retry)


def decide(sit: Situation, params: PackParams) -> Step | None:
    """The next step in the paper's order; None when packed or when no step applies."""
    p = PREDICATES
    if not p["pair_seen"](sit, params) or is_packed(sit):
        return None
    order: tuple[tuple[tuple[str, ...], str], ...] = (
        (("box_misplaced",), TAKE_OUT),
        (("needs_room",), SEPARATE),
        (("box_empty", "pair_placeable"), PLACE_FIRST),
        (("first_shoe_in_box", "pairing_inside_outside"), PLACE_SECOND),
        (("first_shoe_in_box", "contact_allowed", "table_shoe_top"), CONTACT_PLACE),
        (("box_empty", "first_by_contact", "has_top_shoe"), CONTACT_PLACE_FIRST),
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
    """Why the pair cannot go on (the reason a pair that cannot be packed reports): no step applies, or
    the step that would (:func:`decide`) is not in the tree that ran."""
    if not pair_seen(sit):
        return f"expected a pair of shoes, perceived {len(sit.table)} on the table and {len(sit.box)} in the box"
    if is_packed(sit):
        return "the pair is packed"
    if not box_valid(sit):
        box = ", ".join(s.key for s in sit.box)
        return (f"the box holds {box}: a shoe in the box cannot be reoriented, and no step of this tree takes one "
                "out; it needs a hand")
    wanted = decide(sit, params)
    if wanted is not None:
        return f"no step of this tree applies to {combination(sit)}; the paper's planner would run {wanted.signature}"
    return f"no step applies to {combination(sit)} ({'with' if params.use_contact else 'without'} contact)"


def ideal_outcome(sit: Situation, step: Step) -> Situation:
    """The situation a step leaves when it does exactly what it is for (its registry record's ``outcome``)."""
    shoe = step.shoe
    if shoe is None:
        return sit
    outcome = registry.SKILLS[step.skill].outcome
    side = {SideAfter.CHOSEN: step.want_visible, SideAfter.NONE: None, SideAfter.KEPT: shoe.visible_side,
            SideAfter.OPPOSITE_FIRST: _opposite_of_first(sit)}[outcome.side]
    after = replace(shoe, state=outcome.state or shoe.state, visible_side=side, in_box=outcome.in_box,
                    heading=None if outcome.in_box else shoe.heading)  # placed head to toe by the planner
    table = tuple(s for s in sit.table if s is not shoe)
    box = tuple(s for s in sit.box if s is not shoe)
    moved = (replace(sit, table=table, box=box + (after,)) if outcome.in_box
             else replace(sit, table=table + (after,), box=box))
    return uncrowded(moved)  # moved apart, or to room, if it was crowded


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
    """Steps left to packed along the ideal path (:data:`UNREACHABLE` when stuck), room to work taken as given.

    A crowded shoe (touching its partner, its roll blocked) adds no step here: a push that turned its
    shoe as asked achieved its goal even if the shoe came to rest against its partner; parting them is
    the separation's own goal (:func:`crowded`). Counted as a step, it had judged such a push missed,
    which ends the open loop's pair and costs the closed loop a retry.
    """
    path = plan_path(uncrowded(sit), params)
    return UNREACHABLE if path is None else len(path)


def crowded(sit: Situation) -> bool:
    """Some table shoe must be moved to free table before anything else is done with it."""
    return any(s.crowded for s in sit.table)


def uncrowded(sit: Situation) -> Situation:
    """The situation with room to work on every table shoe (what the separation stage leaves)."""
    return replace(sit, table=tuple(replace(s, touching=False, roll_blocked=False) for s in sit.table))


def toppling_count(sit: Situation, params: PackParams) -> int | None:
    """Topples (pushes included) on the ideal path: the paper's toppling count for this situation."""
    path = plan_path(sit, params)
    return None if path is None else sum(1 for s in path if s.toppling)
