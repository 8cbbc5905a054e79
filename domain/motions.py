"""The motions' geometry: what the planners command and what the simulator's experiments replay.

One home for the numbers that decide where the fingertip goes in a push, a gripper rotation and a
release over the box, so the planners (:mod:`skills.params` extends these with their speed) and
the section-plane experiments of the bench (:mod:`cell.bench.experiments`) cannot drift apart.
Lengths in metres, angles in radians, fractions dimensionless. No timing lives here: how fast a
motion runs is the planner's business (``speed_scale`` in skills.params).

The calibrated values (SIDE_DEFAULTS, TOP_DEFAULTS, SLENDER_SIDE_DEFAULTS) were found against the
simulator's section physics; docs/skills.md says how.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from enum import StrEnum
from typing import Any, Self

RELEASE_GAP = 0.01
"""A placed shoe's lowest point above the box floor when the gripper opens (m)."""
RIM_GAP = 0.004
"""Contact placement: the held shoe's lowest point above the box rim when the gripper opens (m)."""
CONTACT_OFFSET = 0.010
"""Contact placement: the held shoe's midline this far inside the wall's inner face (m; the paper's ~10 mm)."""


@dataclass(frozen=True)
class PushMotion:
    """push (bottom -> side): the closed fingertips come down beside the shoe and sweep across it.

    The vertical fingertip starts ``clearance`` from the shoe's side face at ``push_height_fraction``
    of its present height (at least 2 cm above the table) and sweeps to ``push_past_midline`` beyond
    its midline: high enough to tip the sole-up shoe over its edge, far enough to see it over.
    """

    clearance: float = 0.035
    """TCP distance from the shoe's side face before the push."""
    push_height_fraction: float = 0.85
    """Push at this fraction of the shoe's present height above the table."""
    push_past_midline: float = 0.02
    approach_height: float = 0.08
    retreat_height: float = 0.08

    def push_height(self, up: float) -> float:
        """TCP height above the table for a shoe ``up`` tall as it lies now (never below 2 cm)."""
        return max(0.02, self.push_height_fraction * up)


class SideRotation(StrEnum):
    """Which calibrated side -> top rotation fills a ToppleMotion's unset fields (a tree's ``side_topple``).

    ``auto``: chosen from the perceived section (:func:`side_defaults`: slender at across / up >=
    SLENDER_ASPECT, else the paper's); ``paper``: SIDE_DEFAULTS always; ``slender``:
    SLENDER_SIDE_DEFAULTS always.
    """

    AUTO = "auto"
    PAPER = "paper"
    SLENDER = "slender"


@dataclass(frozen=True)
class ToppleMotion:
    """The gripper rotation of Algorithm 1 (topple_side / topple_top). ``None`` fields take a calibration.

    The fingertip goes onto a contact point ``contact_inset`` from the paper's (above the toppling
    edge from the side, above the midline from the top) towards the shoe body and ``press_depth``
    into its top surface, then the tool turns about its flange, ``gripper_length`` from the
    fingertip, until the shoe has turned by theta (1 + ``overshoot``) (domain.toppling.gripper_arc).
    """

    gripper_length: float | None = None
    """L_gripper of eqs. 9-12 (None = the robot's TCP offset: the tool turns about the flange)."""
    approach_distance: float = 0.06
    """Stand-off along the tilted tool axis before moving onto the contact point."""
    press_depth: float | None = None
    """Interference: the contact point moved this far down into the shoe's top surface."""
    contact_inset: float | None = None
    """Contact point moved this far from the paper's (above the edge / midline) towards the shoe body."""
    overshoot: float | None = None
    """Turn the shoe by theta * (1 + overshoot): the soft fingers give way, so aim past the tipping point."""
    retreat_height: float = 0.08
    arc_step: float = 0.05
    """Largest rotation between IK nodes on the gripper arc (rad)."""
    side_rotation: SideRotation = SideRotation.AUTO
    """topple_side only: which calibration its ``None`` fields come from (SideRotation); topple_top ignores it."""

    def __post_init__(self) -> None:
        if str(self.side_rotation) not in tuple(SideRotation):
            raise ValueError(f"side_rotation: expected one of {', '.join(SideRotation)}, got {self.side_rotation!r}")
        object.__setattr__(self, "side_rotation", SideRotation(self.side_rotation))

    def with_defaults(self, defaults: dict[str, float]) -> Self:
        """These parameters with every ``None`` calibration field filled from ``defaults``."""
        changes: dict[str, Any] = {k: v for k, v in defaults.items() if getattr(self, k) is None}
        return replace(self, **changes)

    def calibration(self) -> tuple[float, float, float]:
        """(contact_inset, press_depth, overshoot) once set; ValueError naming impossible or unset values."""
        values = (self.contact_inset, self.press_depth, self.overshoot)
        if any(v is None or not math.isfinite(v) for v in values):
            raise ValueError(f"topple parameters must be finite numbers after defaults, got {values}")
        inset, press, overshoot = (float(v) for v in values)  # type: ignore[arg-type]
        if not (-0.1 <= inset <= 0.1 and 0.0 <= press <= 0.05 and 0.0 <= overshoot <= 2.0):
            raise ValueError(
                f"topple parameters out of range: contact_inset {inset}, press_depth {press}, "
                f"overshoot {overshoot}"
            )
        return inset, press, overshoot


SIDE_DEFAULTS: dict[str, float] = {"contact_inset": 0.025, "press_depth": 0.005, "overshoot": 0.3}
"""topple_side calibration against the simulator's section physics (docs/skills.md): the paper's rotation."""
TOP_DEFAULTS: dict[str, float] = {"contact_inset": 0.015, "press_depth": 0.005, "overshoot": 0.6}
"""topple_top calibration against the simulator's section physics (docs/skills.md)."""
SLENDER_SIDE_DEFAULTS: dict[str, float] = {"contact_inset": 0.08, "press_depth": 0.02, "overshoot": 1.2}
"""topple_side calibration for a slender section (across / up >= SLENDER_ASPECT lying on its side): the
paper's contact, 25 mm from the edge, sits on the rounded lower edge a slender shoe pivots about, and the
fingertip slides off it (the shoe falls back, as the paper's 1/10 for its slender type); this one puts the
fingertip 80 mm in on the flat side face, presses 20 mm (the paper's "large moment is required") and turns
the shoe to theta (1 + 1.2): the shoe reaches its top about 70 % of the time in the section physics."""
SLENDER_ASPECT = 1.4
"""Side-state section across / up from which ``auto`` uses SLENDER_SIDE_DEFAULTS (theta = atan of it,
54.5 deg). The paper's four types lying on their side: 1.69, 1.12, 1.08, 0.85 (catalogue sections)."""


def side_defaults(across: float, up: float, rotation: SideRotation = SideRotation.AUTO) -> dict[str, float]:
    """The calibration a side -> top rotation fills unset fields from, for a side-state section ``across`` x ``up``.

    ``rotation`` is the shoe type's choice (a tree's ``side_topple``): ``paper`` and ``slender`` name
    the calibration; ``auto`` picks by the section: a slender one (across / up >= SLENDER_ASPECT,
    e.g. 125 x 74 mm) gets SLENDER_SIDE_DEFAULTS (onto the flat face, deeper, further), every other
    the paper's.
    """
    rotation = SideRotation(rotation)
    if rotation is SideRotation.AUTO:
        rotation = SideRotation.SLENDER if across >= SLENDER_ASPECT * up else SideRotation.PAPER
    return SLENDER_SIDE_DEFAULTS if rotation is SideRotation.SLENDER else SIDE_DEFAULTS
