"""Room on the table: where a push or topple would roll a shoe, and whether two shoes or a shoe and the box
are too close to work on.

The packing decisions (:mod:`behaviours.decisions`) ask these when they choose which way a free roll goes
and whether a shoe must first be moved to free table. All of it is plan-view geometry on perceived values:
the shoes' footprints (length by width as they lie, along their heading), the box's outline, and the
shoe area where shoes start, which the camera sees whole with a roll's margin (``domain.scene``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from domain.perceived import PerceivedBox, PerceivedShoe
from domain.scene import SHOE_AREA, VisibleSide
from skills.take_out import footprint, gap

TOUCHING_GAP_M = 0.01
"""Two table shoes whose perceived footprints come this close touch: to the camera they are one blob, the
fingers closing on one meet the other, a topple rolls one into the other."""
ROLL_M = 0.08
"""How far a push or topple moves a shoe's midpoint across the table, about (its section's width)."""
CLEAR_OF_PARTNER_M = 0.13
"""Midpoint distance below which a shoe that rolled lies against its partner (one blob to the camera)."""
CLEAR_OF_BOX_M = 0.07
"""A rolled shoe's midpoint nearer the box's outline than this leans on the box (the box's outline breaks)."""
CLEAR_OF_EDGE_M = 0.04
"""How far past the shoe area (domain.scene.SHOE_AREA) a rolled shoe's midpoint may lie: further, and the
shoe reaches the edge of the camera's view."""
BOX_WALL_M = 0.004
"""Wall thickness added to the perceived inner size for the box's outline on the table (a nominal card wall)."""


@dataclass(frozen=True)
class BoxFootprint:
    """Where the box stands on the table, as an oriented rectangle (its outer walls)."""

    centre: tuple[float, float]
    x_axis: tuple[float, float]
    half_size: tuple[float, float]

    def distance(self, xy: NDArray[np.float64]) -> float:
        """From ``xy`` to the box's outline: positive outside, negative inside."""
        rel = np.asarray(xy, dtype=float) - np.asarray(self.centre)
        ax = np.asarray(self.x_axis)
        local = np.abs(np.array([rel @ ax, rel @ np.array([-ax[1], ax[0]])])) - np.asarray(self.half_size)
        return float(np.linalg.norm(np.maximum(local, 0.0))) if (local > 0).any() else float(local.max())


def box_footprint(box: PerceivedBox | None) -> BoxFootprint | None:
    """The perceived box's outline on the table (None without a box, or with one that is not finite)."""
    if box is None:
        return None
    x = np.asarray(box.x_axis, dtype=float)[:2]
    c = np.asarray(box.center, dtype=float)[:2]
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(c)) and np.linalg.norm(x) > 1e-6):
        return None
    x = x / np.linalg.norm(x)
    return BoxFootprint((float(c[0]), float(c[1])), (float(x[0]), float(x[1])),
                        (box.size[0] / 2 + BOX_WALL_M, box.size[1] / 2 + BOX_WALL_M))


def footprints_touch(a: PerceivedShoe, b: PerceivedShoe) -> bool:
    """Whether two perceived shoes' footprints come within :data:`TOUCHING_GAP_M` (False for non-finite ones)."""
    if not all(np.isfinite([s.yaw, s.length, s.width, *np.asarray(s.position)[:2]]).all() for s in (a, b)):
        return False
    return gap(footprint(a), footprint(b)) < TOUCHING_GAP_M


def roll_direction(outward: tuple[float, float] | None, visible: VisibleSide) -> NDArray[np.float64]:
    """Which way a shoe rolls to end with ``visible`` up: towards its other face (``outward``: from its inside
    keypoint to its outside one, on the table)."""
    if outward is None:
        raise ValueError("a shoe whose inside and outside keypoints are unknown rolls no known way")
    direction = np.asarray(outward, dtype=float)
    return direction if visible is VisibleSide.INSIDE else -direction


def clearance(landing: NDArray[np.float64], partner: tuple[float, float] | None, box: BoxFootprint | None,
              area: bool = True) -> float:
    """The least margin (m) a shoe whose midpoint lands at ``landing`` keeps to what it must not reach: its
    partner's midpoint, the box and (``area``) the edge of the shoe area."""
    (x0, x1), (y0, y1) = SHOE_AREA
    x, y = float(landing[0]), float(landing[1])
    margins = [CLEAR_OF_EDGE_M + min(x - x0, x1 - x, y - y0, y1 - y) if area else np.inf]
    if partner is not None:
        margins.append(float(np.linalg.norm(np.asarray(landing) - np.asarray(partner))) - CLEAR_OF_PARTNER_M)
    if box is not None:
        margins.append(box.distance(landing) - CLEAR_OF_BOX_M)
    return float(min(margins))
