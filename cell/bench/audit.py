"""Where a camera pair's perception went wrong without saying so, judged against the simulator's truth.

A perception that reports a problem is not acted on (the tree perceives again), so what ends camera
pairs unexplained is a perception that looked fine and was not: a state or a visible side read
wrong, a shoe placed in the box or out of it, a pose or a size off. The bench wraps the camera's
perception source in :class:`AuditedPerception`, which compares every usable perception with the
oracle's reading of the same instant (:func:`perception.oracle.oracle_perception`) and keeps the
misreads. Only the bench does this: the station's own perception never sees the truth.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from behaviours.perceive import PerceptionSource, expect_pair
from domain.perceived import PerceivedShoe, Perception
from hal.sim.world import CellWorld
from perception.oracle import oracle_perception
from perception.prior import ShoePrior

POSITION_OFF_M = 0.03
"""A shoe's toe-heel midpoint this far from the truth is a pose off (the grasp and the push miss)."""

HEADING_OFF_DEG = 15.0
"""A heading this far from the truth (toe and heel swapped: 180 deg) is a pose off."""

SIZE_OFF_M = 0.02
"""W or H this far from the truth is a size off (the camera's are within 3 mm, median)."""


@dataclass(frozen=True)
class Misread:
    """One usable perception that was wrong: its number in the pair (from 1), what, and how."""

    perception: int
    kind: str
    """``count``, ``where`` (in the box or not), ``state``, ``side``, ``pose`` or ``size``."""
    detail: str

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


def _shoes(p: Perception) -> list[tuple[PerceivedShoe, bool]]:
    return [(s, False) for s in p.shoes] + [(s, True) for s in p.shoes_in_box]


def misread(seen: Perception, truth: Perception, number: int) -> Misread | None:
    """The most basic way ``seen`` differs from ``truth``, or None (``seen`` must be usable)."""
    ours, real = _shoes(seen), _shoes(truth)
    if len(ours) != len(real):
        return Misread(number, "count", f"{len(ours)} shoes perceived, {len(real)} there")
    for shoe, in_box in ours:
        true, true_in_box = min(real, key=lambda t: float(np.linalg.norm(t[0].position[:2] - shoe.position[:2])))
        where = f"shoe at pixels {shoe.pixel_bbox}"
        if in_box != true_in_box:
            return Misread(number, "where", f"{where} read {'in' if in_box else 'out of'} the box, it is not")
        if shoe.state is not true.state:
            return Misread(number, "state", f"{where} read {shoe.state}, it is {true.state}")
        if shoe.visible_side is not true.visible_side:
            return Misread(number, "side", f"{where} read {shoe.visible_side} up, it is {true.visible_side} up")
        off = float(np.linalg.norm(shoe.position[:2] - true.position[:2]))
        heading = abs(math.degrees(math.remainder(shoe.yaw - true.yaw, 2 * math.pi)))
        if off > POSITION_OFF_M or heading > HEADING_OFF_DEG:
            return Misread(number, "pose", f"{where} read {off * 1e3:.0f} mm and {heading:.0f} deg off")
        if abs(shoe.width - true.width) > SIZE_OFF_M or abs(shoe.height - true.height) > SIZE_OFF_M:
            return Misread(number, "size", f"{where} read W x H {shoe.width * 1e3:.0f} x {shoe.height * 1e3:.0f} mm, "
                                           f"it is {true.width * 1e3:.0f} x {true.height * 1e3:.0f} mm")
    return None


class AuditedPerception:
    """A perception source whose usable perceptions are checked against the world's truth (module docstring)."""

    def __init__(self, source: PerceptionSource, world: CellWorld) -> None:
        self.source = source
        self.world = world
        self.count = 0
        self.misreads: list[Misread] = []

    def perceive(self) -> Perception:
        perception = self.source.perceive()
        self.count += 1
        if perception.ok:
            found = misread(perception, oracle_perception(self.world.snapshot()), self.count)
            if found is not None:
                self.misreads.append(found)
        return perception

    def expect_pair(self, prior: ShoePrior | None) -> None:
        self.count = 0
        self.misreads = []
        expect_pair(self.source, prior)


__all__ = ["AuditedPerception", "Misread", "misread"]
