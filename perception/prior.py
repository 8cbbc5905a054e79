"""What the catalogue says of the shoe type being packed, and how perception uses it.

The paper perceives each frame alone. A station packs one known type at a time, and its catalogue
file gives the states it can rest in, its toe-heel length and its section: a reading far from
those is an error of the frame, not news about the shoe. :class:`ShoePrior` holds them; the
pipeline uses it in three places, each saying so in the perception's ``notes``:

- a state the type cannot rest in (read sole up, for a type with no bottom state) is decided again with the keypoint
  that made it seen (:func:`allowed_state`);
- a shoe with only one of toe and heel found gets the other one a nominal length away along the
  shoe's axis (:func:`complete_ends`): on the camera's packing frames (seeds 9000-9004) 36 of 44
  "toe or heel not found" had one of them clearly found, most on half of a packed pair;
- W or H on the table more than :data:`SIZE_TOLERANCE_M` from the section as the shoe lies falls
  back to it (:meth:`ShoePrior.section`): a side shoe's depth edge artefacts read H 3-4 cm high and
  the grasp closed above the shoe. In the box a high H is kept: there it means a shoe on the rim.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from domain.catalogue.loader import ShoeModel, load_box
from domain.scene import ShoeState, VisibleSide
from perception.geometry import HEEL, TOE, TOPLINE, classify_state

SIZE_TOLERANCE_M = 0.015
"""How far W or H of a shoe on the table may read from its section before the section is used
(camera H on packing frames: 5th-95th percentile -13 to +23 mm of the truth; artefacts 30-40 mm)."""

END_SEARCH = 0.25
"""A weak toe or heel peak within this fraction of the length of where the nominal length puts it is
taken (the network found it, only faintly); else the nominal place is."""


@dataclass(frozen=True)
class ShoePrior:
    """The catalogue's facts about one shoe type that perception may rely on (metres)."""

    shoe_type: str
    length: float
    width: float
    """Section width (across the sole), top state."""
    height: float
    """Section height (sole to collar), top state."""
    stable_states: frozenset[ShoeState]
    box_size: tuple[float, float, float] | None = None
    """Inner (length, width, height) of the type's box (its ``default_box``), None if not known."""
    box_wall: float = 0.004

    @classmethod
    def from_model(cls, model: ShoeModel) -> ShoePrior:
        size = model.size
        box = load_box(model.default_box)
        return cls(model.name, size.length, size.width, size.height,
                   frozenset(ShoeState(s) for s in model.stable_states), box.size, box.wall)

    @property
    def slimmest_in_box(self) -> float:
        """How thin the type may look on its side in the box: half its section across (the wall beside it
        hides the rest from the camera), at least 3 cm."""
        return max(0.03, 0.5 * min(self.width, self.height))

    def section(self, state: ShoeState) -> tuple[float, float]:
        """(W across, H up) of the section as a shoe in ``state`` lies: on its side, its height lies across."""
        return (self.height, self.width) if state is ShoeState.SIDE else (self.width, self.height)


def allowed_state(confidence: NDArray[np.float64], threshold: float | Sequence[float], kp_px: NDArray[np.float64],
                  prior: ShoePrior) -> tuple[ShoeState, VisibleSide | None, tuple[bool, ...], str | None]:
    """The state rule (eq. s1) kept to the states the type can rest in, with a note when that changed it.

    A type that cannot lie sole up read bottom had its topline taken as hidden; with the topline seen
    the rule decides between top and side again. A state still not allowed stands: the caller
    refuses it (no pose).
    """
    state, side, visible = classify_state(confidence, threshold, kp_px)
    if state in prior.stable_states or state is not ShoeState.BOTTOM:
        return state, side, visible, None
    seen = np.array(confidence, float).copy()
    seen[TOPLINE] = max(1.0, float(seen[TOPLINE]))
    new_state, side, visible = classify_state(seen, threshold, kp_px)
    return new_state, side, visible, f"read bottom up, which a {prior.shoe_type} cannot rest in: {new_state}"


def complete_ends(kp_px: NDArray[np.float64], visible: tuple[bool, ...], mask: NDArray[np.bool_],
                  length_px: float) -> tuple[NDArray[np.float64], str] | None:
    """The keypoints with a missing toe or heel put a nominal length from the found one, or None.

    ``length_px``: the type's toe-heel length in pixels at the shoe. The missing end lies along the
    blob's principal axis, on the side of its centroid; the network's own weak peak is kept when it
    lies within :data:`END_SEARCH` of that place. Returns the keypoints and what was done (a note).
    """
    if visible[TOE] == visible[HEEL]:
        return None
    found, missing = (TOE, HEEL) if visible[TOE] else (HEEL, TOE)
    ys, xs = np.nonzero(mask)
    if len(xs) < 10:
        return None
    pts = np.column_stack([xs, ys]).astype(float)
    centroid = pts.mean(axis=0)
    _, vectors = np.linalg.eigh(np.cov((pts - centroid).T))
    axis = vectors[:, -1]
    if float((centroid - kp_px[found]) @ axis) < 0:
        axis = -axis
    nominal = kp_px[found] + length_px * axis
    out = kp_px.copy()
    names = {TOE: "toe", HEEL: "heel"}
    if float(np.linalg.norm(kp_px[missing] - nominal)) <= END_SEARCH * length_px:
        return out, f"{names[missing]} taken at its weak peak, where the type's length from the {names[found]} puts it"
    out[missing] = nominal
    return out, f"{names[missing]} not found: placed the type's length from the {names[found]}"


def size_or_section(width: float, height: float, state: ShoeState, prior: ShoePrior) -> tuple[float, float, str | None]:
    """W and H as measured, or the section's where a reading is off by more than the tolerance (with a note)."""
    w0, h0 = prior.section(state)
    notes = []
    if not math.isfinite(width) or abs(width - w0) > SIZE_TOLERANCE_M:
        notes.append(f"W {width * 1e3:.0f} mm")
        width = w0
    if not math.isfinite(height) or abs(height - h0) > SIZE_TOLERANCE_M:
        notes.append(f"H {height * 1e3:.0f} mm")
        height = h0
    if not notes:
        return width, height, None
    return width, height, (f"{' and '.join(notes)} far from the {prior.shoe_type} section as it lies "
                           f"({w0 * 1e3:.0f} x {h0 * 1e3:.0f} mm): the section's used")


__all__ = ["SIZE_TOLERANCE_M", "ShoePrior", "allowed_state", "complete_ends", "size_or_section"]
