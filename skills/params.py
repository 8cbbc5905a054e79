"""Tunable parameters of the skills (metres, radians, fractions); per-shoe-type values come from tree data."""

from __future__ import annotations

from dataclasses import dataclass, replace
from enum import StrEnum

from skills.trajectory import DEFAULT_SPEED_SCALE


@dataclass(frozen=True)
class PickPlaceParams:
    """Pick from above and place: heights relative to the shoe's top surface, the box rim or floor."""

    approach_height: float = 0.08
    """TCP above the grasp (or release) pose before the straight descent."""
    grasp_depth: float = 0.015
    """How far the closed fingertips (TCP) sink below the shoe's top surface when grasping."""
    transfer_clearance: float = 0.06
    """A held shoe's lowest point stays this far above the box rim during the transfer."""
    release_gap: float = 0.01
    """The shoe's lowest point above the box floor when the gripper opens."""
    retreat_height: float = 0.10
    """TCP rise after the release."""
    sole_clearance: float | None = None
    """None: the paper's trisection point. A length: place a side-state shoe with its sole this far from its
    wall (B for the first shoe, C for the second) instead, leaving the middle of the box free."""
    speed_scale: float = DEFAULT_SPEED_SCALE
    grip_pressure: float = 1.0
    """Supply fraction (0..1, 1 = full) the gripper closes on the shoe with (a tree's ``grip_pressure``);
    the release vents, whatever this is."""

    def __post_init__(self) -> None:
        for name in ("approach_height", "grasp_depth", "transfer_clearance", "release_gap", "retreat_height"):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"{name} must be a non-negative length, got {getattr(self, name)}")
        if not 0.0 < self.grip_pressure <= 1.0:  # also refuses NaN
            raise ValueError(f"grip_pressure must be a supply fraction in (0, 1], got {self.grip_pressure}")


@dataclass(frozen=True)
class ContactPlaceParams(PickPlaceParams):
    """contact_place: the shoe's midline sits ``offset_m`` inside the wall, ``rim_gap`` above the rim."""

    offset_m: float = 0.010
    rim_gap: float = 0.004


class SideRotation(StrEnum):
    """Which calibrated side -> top rotation topple_side fills unset fields from (a tree's ``side_topple``).

    ``auto``: chosen from the perceived section (:func:`skills.topple.side_defaults`: slender at
    across / up >= SLENDER_ASPECT, else the paper's); ``paper``: SIDE_DEFAULTS always; ``slender``:
    SLENDER_SIDE_DEFAULTS always.
    """

    AUTO = "auto"
    PAPER = "paper"
    SLENDER = "slender"


@dataclass(frozen=True)
class ToppleParams:
    """topple_side / topple_top. ``None`` fields take the skill's calibrated default (SIDE/TOP_DEFAULTS)."""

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
    speed_scale: float = DEFAULT_SPEED_SCALE
    side_rotation: SideRotation = SideRotation.AUTO
    """topple_side only: which calibration its ``None`` fields come from (SideRotation); topple_top ignores it."""

    def __post_init__(self) -> None:
        if str(self.side_rotation) not in tuple(SideRotation):
            raise ValueError(f"side_rotation: expected one of {', '.join(SideRotation)}, got {self.side_rotation!r}")
        object.__setattr__(self, "side_rotation", SideRotation(self.side_rotation))

    def with_defaults(self, defaults: dict[str, float]) -> ToppleParams:
        """These parameters with every ``None`` calibration field filled from ``defaults``."""
        return replace(self, **{k: v for k, v in defaults.items() if getattr(self, k) is None})


SIDE_DEFAULTS: dict[str, float] = {"contact_inset": 0.025, "press_depth": 0.005, "overshoot": 0.3}
"""topple_side calibration against hal.sim's section physics (docs/skills.md)."""
TOP_DEFAULTS: dict[str, float] = {"contact_inset": 0.015, "press_depth": 0.005, "overshoot": 0.6}
"""topple_top calibration against hal.sim's section physics (docs/skills.md)."""
SLENDER_SIDE_DEFAULTS: dict[str, float] = {"contact_inset": 0.08, "press_depth": 0.02, "overshoot": 1.2}
"""topple_side calibration for a slender section (across / up >= SLENDER_ASPECT lying on its side, a high
heel): the paper's contact, 25 mm from the edge, sits on the rounded lower edge a slender shoe pivots
about, and the fingertip slides off it (the shoe falls back, as the paper's 1/10); this one puts the
fingertip 80 mm in on the flat side face, presses 20 mm (the paper's "large moment is required") and
turns the shoe to theta (1 + 1.2): the shoe reaches its top about 70 % of the time in hal.sim."""
SLENDER_ASPECT = 1.4
"""Side-state section across / up from which topple_side's ``auto`` uses SLENDER_SIDE_DEFAULTS (theta = atan of it,
54.5 deg). The paper's types lying on their side: high heel 1.69, leather 1.12, sports 1.08, sandal 0.85."""
SIDE_TOPPLE = ToppleParams(side_rotation=SideRotation.PAPER).with_defaults(SIDE_DEFAULTS)
SLENDER_SIDE_TOPPLE = ToppleParams(side_rotation=SideRotation.SLENDER).with_defaults(SLENDER_SIDE_DEFAULTS)
TOP_TOPPLE = ToppleParams().with_defaults(TOP_DEFAULTS)


@dataclass(frozen=True)
class PushParams:
    """push (bottom -> side): the fingertips come down beside the shoe and sweep across it."""

    clearance: float = 0.035
    """TCP distance from the shoe's side face before the push."""
    push_height_fraction: float = 0.85
    """Push at this fraction of the shoe's present height above the table."""
    push_past_midline: float = 0.02
    approach_height: float = 0.08
    retreat_height: float = 0.08
    speed_scale: float = DEFAULT_SPEED_SCALE
