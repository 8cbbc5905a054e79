"""A pair's tracked belief: which perceived shoe is the left one, carried from frame to frame.

Seen from above, a side shoe's visible face (inside or outside up) follows from two facts: its
handedness and which way its upper faces. The network reads the second well: the topline keypoint
lies on the flank the collar faces, right for all 641 side shoes of the camera's packing frames on
seeds 9000-9004 (table and box). The first is what the inside/outside cue decides, and where that cue
is faint on purpose (both profiles arched, one a shade darker) it is a coin flip (68 of 130 right,
against 203 of 209 for a clear cue). Two facts of a pair make the
handedness far easier to know than the cue of one frame:

- a pair is one left and one right shoe, so the shoe with more evidence for "left" is the left one;
- a shoe keeps its handedness while the robot topples, pushes or places it, and between two
  perceptions the robot moves at most one shoe, so the one that stayed where it was is the same
  shoe and the other one is the shoe that was moved.

So :class:`PairBelief` sums, per shoe, the evidence (log-odds of "left") of every frame of the pair:
a top or bottom shoe shows both flanks, and which of them the outside keypoint lies on is its
handedness; a side shoe's inside/outside confidences with its topline's flank. It then decides the
pair jointly and writes each shoe's visible side (and its outside and inside labels) from its
handedness and its own geometry. A shoe in the box that stayed where it lay keeps the state it lay
in: the robot never turns a packed shoe over, and a half of a packed pair is the crop the network
reads worst (a side shoe read top up ended pairs the simulator's checks pass). Only earlier perceptions go into it, never ground truth. A frame
whose clear reading contradicts an established belief is not guessed at: it comes back with a
problem (the tree perceives again), and it counts, so a contradiction that persists wears the
belief down instead of stopping the pair.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from domain.perceived import PerceivedShoe, Perception
from domain.scene import ShoeState, VisibleSide
from perception.geometry import HEEL, INSIDE, OUTSIDE, TOE, TOPLINE

FLANK_EVIDENCE = 1.5
"""Log-odds of "left" that a top or bottom shoe's side keypoints give at their usual separation
(:data:`FLANK_SEPARATION`): they sit on opposite flanks, so which is where is the handedness. On a
type with a faint side cue they are sometimes swapped (6 of 37 top shoes on seeds 9000-9004, all at
separations 0.21-0.29), so one such frame outweighs a faint side cue but not a clear one."""

FLANK_SEPARATION = 0.35
"""Outside-inside distance across the heading, over the toe-heel length, of a top shoe (0.29-0.39)."""

SIDE_EVIDENCE_MAX = 4.0
"""Cap on a side shoe's log-odds from its inside/outside confidences (an oracle's are 1 and 0)."""

STILL_M = 0.05
"""A shoe whose toe-heel midpoint is this close to where a shoe was is that shoe, if it is the only
candidate by :data:`CLEAR_MARGIN_M`: a perceived position wanders 1-2 cm between frames, the other
shoe of the pair lies a shoe's width (8 cm and more) away."""

CLEAR_MARGIN_M = 0.03
"""How much further the other candidate must be for an identity to count as clear."""

CLEAR_EVIDENCE = 1.0
"""Log-odds from which a frame's reading counts as clear."""

ESTABLISHED_EVIDENCE = 2.0
"""Log-odds from which a tracked belief counts as established (two clear frames that agree): a clear
reading against it is perceived again, not guessed. A single frame is no such belief: the network
reads the same sole-up shoe left in one frame and right in the next (seed 9102), and a
belief of one frame against the next would have asked for a third, and a fourth, until the pair
gave up."""


def lateral(keypoints: NDArray[np.float64], index: int) -> float:
    """Signed distance of a keypoint from the heel->toe line, in toe-heel lengths (+ left of heading)."""
    heel, toe = keypoints[HEEL, :2], keypoints[TOE, :2]
    heading = toe - heel
    length_sq = float(heading @ heading)
    if length_sq < 1e-12:
        return 0.0
    v = keypoints[index, :2] - heel
    return float(heading[0] * v[1] - heading[1] * v[0]) / length_sq


def plus_y_up(shoe: PerceivedShoe) -> bool:
    """Whether a side shoe lies with the face at +Y of its own frame up: its collar (the topline) then
    faces right of heel->toe, since the shoe's up axis turned onto the table's right."""
    return lateral(shoe.keypoints, TOPLINE) < 0.0


def left_evidence(shoe: PerceivedShoe) -> float:
    """This frame's log-odds that the shoe is a left one (a left shoe's outside face is its +Y face).

    A side shoe's inside/outside reading is the ratio of the two maps' peaks (their calibrated
    thresholds differ by under 1 %, so raw peaks compare like relative ones)."""
    if shoe.state is ShoeState.SIDE:
        outside = max(shoe.confidence[OUTSIDE], 1e-3)
        inside = max(shoe.confidence[INSIDE], 1e-3)
        outside_up = float(np.clip(math.log(outside / inside), -SIDE_EVIDENCE_MAX, SIDE_EVIDENCE_MAX))
        return outside_up if plus_y_up(shoe) else -outside_up
    separation = lateral(shoe.keypoints, OUTSIDE) - lateral(shoe.keypoints, INSIDE)
    outside_left = FLANK_EVIDENCE * float(np.clip(separation / FLANK_SEPARATION, -1.0, 1.0))
    return -outside_left if shoe.state is ShoeState.BOTTOM else outside_left  # sole up: flanks mirrored


def as_handed(shoe: PerceivedShoe, left: bool) -> PerceivedShoe:
    """The shoe with its visible side and its outside/inside labels made to agree with ``left``."""
    side: VisibleSide | None = shoe.visible_side
    if shoe.state is ShoeState.SIDE:
        side = VisibleSide.OUTSIDE if plus_y_up(shoe) == left else VisibleSide.INSIDE
        if side is shoe.visible_side:
            return shoe
    elif (left_evidence(shoe) > 0.0) == left:
        return shoe
    swap = list(range(len(shoe.confidence)))
    swap[OUTSIDE], swap[INSIDE] = INSIDE, OUTSIDE
    return replace(shoe, keypoints=shoe.keypoints[swap], visible=tuple(shoe.visible[i] for i in swap),
                   confidence=tuple(shoe.confidence[i] for i in swap), visible_side=side)


def in_state(shoe: PerceivedShoe, state: ShoeState, side: VisibleSide | None) -> PerceivedShoe:
    """The shoe read in ``state`` (with ``side`` up), its visibility flags as eq. s1 has them then."""
    visible = list(shoe.visible)
    visible[TOPLINE] = state is not ShoeState.BOTTOM
    visible[OUTSIDE] = state is not ShoeState.SIDE or side is VisibleSide.OUTSIDE
    visible[INSIDE] = state is not ShoeState.SIDE or side is VisibleSide.INSIDE
    return replace(shoe, state=state, visible_side=side, visible=tuple(visible))


@dataclass
class _Tracked:
    position: NDArray[np.float64]
    left: float
    """Summed log-odds of "left" over the pair's frames."""
    in_box: bool
    state: ShoeState
    visible_side: VisibleSide | None
    is_left: bool = True
    """The handedness the pair's belief gave it then."""


class PairBelief:
    """The handedness of a pair's two shoes, tracked over the perceptions of one pair (module docstring).

    ``update`` takes each perception in order and returns it with the belief applied; ``reset``
    starts a new pair.
    """

    def __init__(self) -> None:
        self._tracked: list[_Tracked] = []

    def reset(self) -> None:
        self._tracked = []

    def update(self, perception: Perception) -> Perception:
        shoes = list(perception.shoes) + list(perception.shoes_in_box)
        if not shoes or len(shoes) > 2:
            return perception  # nothing seen, or not a pair: nothing to carry or to decide
        positions = [np.asarray(s.position[:2], float) for s in shoes]
        seen = [left_evidence(s) for s in shoes]
        matches, stayed = self._identities(positions)
        problems: list[str] = []
        evidence: list[float] = []
        for shoe, frame, match in zip(shoes, seen, matches, strict=True):
            carried = 0.0 if match is None else self._tracked[match].left
            if abs(carried) >= ESTABLISHED_EVIDENCE and abs(frame) >= CLEAR_EVIDENCE and carried * frame < 0:
                problems.append(f"shoe at pixels {shoe.pixel_bbox} reads as a {_hand(frame)} shoe but was tracked as "
                                f"the {_hand(carried)} one: perceiving again")
            evidence.append(carried + frame)  # the contradiction counts too: one that persists wears the belief down
        # a shoe not seen now keeps its belief only when the seen ones are known: else which one it is is not
        unseen = [t for i, t in enumerate(self._tracked) if i not in matches] if stayed is not None else []
        left = _decide(evidence + [t.left for t in unseen[:2 - len(shoes)]])[:len(shoes)]
        handed = [as_handed(s, is_left) for s, is_left in zip(shoes, left, strict=True)]
        notes = [f"shoe at pixels {new.pixel_bbox}: {new.visible_side} up, from the pair's tracked handedness "
                 f"(the frame read {old.visible_side})" for old, new in zip(shoes, handed, strict=True)
                 if new.visible_side is not old.visible_side]
        n = len(perception.shoes)
        if stayed is not None and stayed >= n:  # a shoe in the box that stayed put: nothing turned it over
            before = self._tracked[matches[stayed]]  # type: ignore[index]
            now = handed[stayed]
            side = _side_kept(before, now, left[stayed])
            if before.in_box and (now.state, now.visible_side) != (before.state, side):
                handed[stayed] = in_state(now, before.state, side)
                notes.append(f"shoe in the box at pixels {now.pixel_bbox} read {now.state}"
                             f"{'' if now.visible_side is None else '-' + now.visible_side} where it lay "
                             f"{before.state}{'' if before.visible_side is None else '-' + before.visible_side} "
                             "and stayed: kept as it lay")
        self._tracked = [_Tracked(p, e, i >= n, h.state, h.visible_side, is_left)
                         for i, (p, e, h, is_left) in enumerate(zip(positions, evidence, handed, left, strict=True))]
        self._tracked += unseen[:2 - len(shoes)]
        return replace(perception, shoes=tuple(handed[:n]), shoes_in_box=tuple(handed[n:]),
                       problems=perception.problems + tuple(problems), notes=perception.notes + tuple(notes))

    def _identities(self, positions: list[NDArray[np.float64]]) -> tuple[list[int | None], int | None]:
        """For each perceived shoe, the index of the tracked shoe it is (None when that is not clear), and
        which perceived shoe stayed where a tracked one was (None if none clearly did)."""
        tracked = [t.position for t in self._tracked]
        if not tracked:
            return [None] * len(positions), None
        d = np.array([[float(np.linalg.norm(p - q)) for q in tracked] for p in positions])
        i, j = np.unravel_index(int(np.argmin(d)), d.shape)
        others = np.delete(d[i], j).tolist() + np.delete(d[:, j], i).tolist()
        if d[i, j] > STILL_M or (others and min(others) < d[i, j] + CLEAR_MARGIN_M):
            return [None] * len(positions), None
        matches: list[int | None] = [None] * len(positions)
        matches[int(i)] = int(j)
        if len(positions) == 2 and len(tracked) == 2:
            matches[1 - int(i)] = 1 - int(j)  # the one that did not stay is the one the robot moved
        return matches, int(i)


def _side_kept(before: _Tracked, now: PerceivedShoe, is_left: bool) -> VisibleSide | None:
    """The visible side of a box shoe that stayed as it lay: the state it lay in, its side from the pair's
    handedness now. Read in the same state, the side the belief derives now (its evidence has grown since,
    and with it a faint cue's first reading may have turned: the first shoe of a pair whose second
    shoe has just come in); read in another state, the side it had, turned if the handedness turned."""
    if before.visible_side is None:
        return None
    if now.state is before.state:
        return now.visible_side
    return before.visible_side if is_left == before.is_left else before.visible_side.opposite()


def _decide(left: list[float]) -> list[bool]:
    """Handedness of the tracked shoes from their evidence: a pair is one left and one right shoe."""
    if len(left) == 2:
        first_left = left[0] >= left[1]
        return [first_left, not first_left]
    return [value >= 0.0 for value in left]


def _hand(evidence: float) -> str:
    return "left" if evidence > 0 else "right"


__all__ = ["PairBelief", "as_handed", "lateral", "left_evidence"]
