"""Tunable parameters of the skills (metres, radians, fractions); per-shoe-type values come from tree data.

The motions' geometry and its calibration live in :mod:`domain.motions`, the one home the simulator's
experiments read too; these classes add what only a planner needs (speed, grip pressure).
"""

from __future__ import annotations

from dataclasses import dataclass

from domain.motions import (
    CONTACT_OFFSET,
    RELEASE_GAP,
    RIM_GAP,
    SIDE_DEFAULTS,
    SLENDER_ASPECT,
    SLENDER_SIDE_DEFAULTS,
    TOP_DEFAULTS,
    PushMotion,
    SideRotation,
    ToppleMotion,
    side_defaults,
)
from skills.trajectory import DEFAULT_SPEED_SCALE

__all__ = [
    "SIDE_DEFAULTS",
    "SIDE_TOPPLE",
    "SLENDER_ASPECT",
    "SLENDER_SIDE_DEFAULTS",
    "SLENDER_SIDE_TOPPLE",
    "TOP_DEFAULTS",
    "TOP_TOPPLE",
    "ContactPlaceParams",
    "PickPlaceParams",
    "PushParams",
    "SideRotation",
    "ToppleParams",
    "side_defaults",
]


@dataclass(frozen=True)
class PickPlaceParams:
    """Pick from above and place: heights relative to the shoe's top surface, the box rim or floor."""

    approach_height: float = 0.08
    """TCP above the grasp (or release) pose before the straight descent."""
    grasp_depth: float = 0.015
    """How far the closed fingertips (TCP) sink below the shoe's top surface when grasping."""
    transfer_clearance: float = 0.06
    """A held shoe's lowest point stays this far above the box rim during the transfer."""
    release_gap: float = RELEASE_GAP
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
    least_weight_n: float = 0.5
    """After the lift the flange must feel at least this much more weight (N) than before the grasp: every
    shoe weighs over 50 g, and a grasp whose hold signal says yes on air is caught before it carries nothing."""
    max_grasp_shift: float = 0.03
    """How far off its toe-heel midpoint a shoe beside a box wall (inside or out) may be grasped, so that the
    gripper clears the wall on the way up (skills.pick.grasp_clear_of_walls; within the fingers' 40 mm hold)."""

    def __post_init__(self) -> None:
        for name in ("approach_height", "grasp_depth", "transfer_clearance", "release_gap", "retreat_height",
                     "least_weight_n", "max_grasp_shift"):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"{name} must be a non-negative length, got {getattr(self, name)}")
        if not 0.0 < self.grip_pressure <= 1.0:  # also refuses NaN
            raise ValueError(f"grip_pressure must be a supply fraction in (0, 1], got {self.grip_pressure}")


@dataclass(frozen=True)
class ContactPlaceParams(PickPlaceParams):
    """contact_place: the shoe's midline sits ``offset_m`` inside the wall, ``rim_gap`` above the rim."""

    offset_m: float = CONTACT_OFFSET
    rim_gap: float = RIM_GAP


@dataclass(frozen=True)
class ToppleParams(ToppleMotion):
    """topple_side / topple_top: the rotation's geometry (domain.motions.ToppleMotion) and its speed.

    ``None`` fields take the skill's calibrated default (SIDE/TOP_DEFAULTS, via ``with_defaults``).
    """

    speed_scale: float = DEFAULT_SPEED_SCALE


SIDE_TOPPLE = ToppleParams(side_rotation=SideRotation.PAPER).with_defaults(SIDE_DEFAULTS)
SLENDER_SIDE_TOPPLE = ToppleParams(side_rotation=SideRotation.SLENDER).with_defaults(SLENDER_SIDE_DEFAULTS)
TOP_TOPPLE = ToppleParams().with_defaults(TOP_DEFAULTS)


@dataclass(frozen=True)
class PushParams(PushMotion):
    """push (bottom -> side): the sweep's geometry (domain.motions.PushMotion) and its speed."""

    speed_scale: float = DEFAULT_SPEED_SCALE
