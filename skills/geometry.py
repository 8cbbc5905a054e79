"""Shoe and box geometry the planners read off the perceived keypoints (eq. 5, section axes, box targets)."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from domain.perceived import PerceivedBox, PerceivedShoe
from domain.scene import VisibleSide
from skills.results import precondition

UP = np.array([0.0, 0.0, 1.0])


def eq5_grasp_angle(
    heel: NDArray[np.float64], toe: NDArray[np.float64], reference: NDArray[np.float64] | None = None
) -> float:
    """Eq. 5: theta_grasp = atan2(H0T0 x HT, H0T0 . HT) in the table plane (reference H0T0 = base x axis)."""
    ht = np.asarray(toe, dtype=float)[:2] - np.asarray(heel, dtype=float)[:2]
    ref = np.array([1.0, 0.0]) if reference is None else np.asarray(reference, dtype=float)[:2]
    if float(np.linalg.norm(ht)) < 1e-6:
        raise precondition("toe and heel keypoints coincide: no heading")
    cross = ref[0] * ht[1] - ref[1] * ht[0]
    return math.atan2(cross, float(ref @ ht))


def horizontal_unit(v: NDArray[np.float64], what: str) -> NDArray[np.float64]:
    h = np.array([v[0], v[1], 0.0])
    n = float(np.linalg.norm(h))
    if n < 1e-4:
        raise precondition(f"{what}: no horizontal direction (keypoints on top of each other)")
    return h / n


def validate_shoe(shoe: PerceivedShoe) -> None:
    """Refuse a perceived shoe with non-finite or impossible numbers (a precondition failure)."""
    kp = np.asarray(shoe.keypoints, dtype=float)
    if kp.shape != (5, 3):
        raise precondition(f"shoe keypoints must be 5 x 3, got {kp.shape}")
    if not np.all(np.isfinite(kp)) or not np.all(np.isfinite(shoe.position)) or not math.isfinite(shoe.yaw):
        raise precondition("the perceived shoe has NaN or infinite keypoints, position or yaw")
    for name in ("width", "height", "length"):
        v = float(getattr(shoe, name))
        if not math.isfinite(v) or not 0.01 <= v <= 0.5:
            raise precondition(f"the perceived shoe {name} {v} m is not a plausible shoe size")


def across_axis(shoe: PerceivedShoe) -> NDArray[np.float64]:
    """Horizontal unit vector perpendicular to the shoe's heel->toe heading (left of it)."""
    x = np.array([math.cos(shoe.yaw), math.sin(shoe.yaw), 0.0])
    return np.cross(UP, x)


def _across_component(shoe: PerceivedShoe, point: NDArray[np.float64], what: str) -> NDArray[np.float64]:
    n = across_axis(shoe)
    d = float((np.asarray(point) - np.asarray(shoe.position)) @ n)
    if abs(d) < 1e-3:
        raise precondition(f"{what}: the keypoint lies on the shoe's midline, no side can be told")
    return n * math.copysign(1.0, d)


def side_state_z(shoe: PerceivedShoe) -> NDArray[np.float64]:
    """Horizontal sole->upper direction of a side-state shoe: towards the topline keypoint, across X."""
    if not shoe.visible[2]:
        raise precondition("the topline keypoint is not visible: cannot tell where the upper is")
    return _across_component(shoe, shoe.keypoint("topline"), "topline")


def face_direction(shoe: PerceivedShoe, side: VisibleSide) -> NDArray[np.float64]:
    """Horizontal direction from the midline towards the ``side`` face keypoint (top or bottom state)."""
    idx = 3 if side is VisibleSide.OUTSIDE else 4
    if not shoe.visible[idx]:
        raise precondition(f"the {side} keypoint is not visible")
    return _across_component(shoe, shoe.keypoints[idx], str(side))


def box_floor_z(box: PerceivedBox) -> float:
    return float(box.center[2])


def box_rim_z(box: PerceivedBox) -> float:
    return float(box.p_b[2])


def trisection(box: PerceivedBox, near_b: bool) -> NDArray[np.float64]:
    """Trisection point of P_B P_C (closer to P_B if ``near_b``) at floor height."""
    pb, pc = np.asarray(box.p_b, dtype=float), np.asarray(box.p_c, dtype=float)
    p = pb + (pc - pb) / 3.0 if near_b else pb + 2.0 * (pc - pb) / 3.0
    return np.array([p[0], p[1], box_floor_z(box)])


def yaw_between(a: NDArray[np.float64], b: NDArray[np.float64]) -> float:
    """Rotation about world z (rad, in (-pi, pi]) that turns horizontal direction a onto b."""
    return math.atan2(float(a[0] * b[1] - a[1] * b[0]), float(a[0] * b[0] + a[1] * b[1]))


def rotate_z(v: NDArray[np.float64], angle: float) -> NDArray[np.float64]:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]])


def validate_box(box: PerceivedBox | None) -> PerceivedBox:
    if box is None:
        raise precondition("no box in the perception: nothing to place into")
    vals = [box.p_a, box.p_b, box.p_c, box.center, box.x_axis, box.y_axis, np.asarray(box.size)]
    if not all(np.all(np.isfinite(np.asarray(v, dtype=float))) for v in vals):
        raise precondition("the perceived box has NaN or infinite values")
    return box
