"""From keypoints to what the planner needs: state (eq. s1), pose, grasp yaw (eq. 5), W and H, roll.

The state rule reads keypoint visibility (heat-map confidence above a threshold):
top if every keypoint is seen, side if the inside or the outside point is hidden, bottom if the
topline is hidden. When more than one of topline/inside/outside falls below the threshold, the
least confident one decides (a tie-break eq. s1 leaves open). In the side state the visible face is
the one whose keypoint is seen: inside hidden -> the outside looks up.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from domain.perceived import KEYPOINT_NAMES
from domain.scene import ShoeState, VisibleSide

VISIBILITY_THRESHOLD = 0.5
"""Heat-map peak confidence above which a keypoint counts as visible."""

TOE, HEEL, TOPLINE, OUTSIDE, INSIDE = (KEYPOINT_NAMES.index(n) for n in
                                       ("toe", "heel", "topline", "outside", "inside"))


SIDE_SEPARATION = 0.15
"""Outside-inside distance over toe-heel distance below which the two side keypoints are one spot.

Seen from above, a shoe on its sole (top) or on its upper (bottom) shows its outside and inside
keypoints on opposite flanks, about 0.35 of its length apart; a shoe on its side shows one face,
and both maps peak at its centre (the hidden one weaker). On held-out renders the two groups lie at
0.31-0.39 and 0.007-0.06 (10th-90th percentile)."""


def classify_state(confidence: NDArray[np.float64] | tuple[float, ...],
                   threshold: float | Sequence[float] | NDArray[np.float64] = VISIBILITY_THRESHOLD,
                   keypoints: NDArray[np.float64] | None = None,
                   ) -> tuple[ShoeState, VisibleSide | None, tuple[bool, ...]]:
    """Eq. s1 on keypoint confidences (KEYPOINT_NAMES order): state, visible side, visibility flags.

    ``threshold`` is one value for all keypoints or one per keypoint (calibrated heat maps differ in
    their typical peak height); the least confident hidden keypoint is the one furthest below its own
    threshold (smallest confidence / threshold).

    With the predicted ``keypoints`` (5 x 2, any frame that keeps ratios: pixels or metres), where
    they are decides whether the outside and inside points are both seen: two peaks on one spot
    (:data:`SIDE_SEPARATION`) cannot both be keypoints that lie on opposite flanks, so only the
    stronger (relative to its threshold) is visible; two peaks apart are both visible. Their
    confidences overlap far more than their positions do (a medial face lights the outside map too).

    A side shoe's topline counts as seen whatever its map's peak: only a sole up hides the collar
    (that is what makes the state bottom), and on its side the collar faces across, in view. Its
    map's peak is where the collar is even when faint: the flank it lies on was right for all 641
    side shoes of the camera's packing frames (seeds 9000-9004), and the skills need it to tell
    where the upper is (55 placements were refused on seeds 9100-9109 for a topline below threshold).
    """
    conf = np.asarray(confidence, float).reshape(-1)
    if conf.shape != (len(KEYPOINT_NAMES),):
        raise ValueError(f"confidence: expected {len(KEYPOINT_NAMES)} values, got {conf.shape}")
    thr = np.broadcast_to(np.asarray(threshold, float), conf.shape)
    visible = [bool(c >= t) for c, t in zip(conf, thr, strict=True)]
    relative = conf / np.maximum(thr, 1e-9)
    if keypoints is not None:
        kp = np.asarray(keypoints, float).reshape(len(KEYPOINT_NAMES), -1)[:, :2]
        length = float(np.linalg.norm(kp[TOE] - kp[HEEL]))
        if length > 0:
            if float(np.linalg.norm(kp[OUTSIDE] - kp[INSIDE])) / length < SIDE_SEPARATION:
                outside_up = bool(relative[OUTSIDE] >= relative[INSIDE])
                visible[OUTSIDE], visible[INSIDE] = outside_up, not outside_up
                visible[TOPLINE] = True
                return ShoeState.SIDE, VisibleSide.OUTSIDE if outside_up else VisibleSide.INSIDE, tuple(visible)
            visible[OUTSIDE] = visible[INSIDE] = True
    flags = tuple(visible)
    hidden = [i for i in (TOPLINE, OUTSIDE, INSIDE) if not flags[i]]
    if not hidden:
        return ShoeState.TOP, None, flags
    weakest = min(hidden, key=lambda i: relative[i])
    if weakest == TOPLINE:
        return ShoeState.BOTTOM, None, flags
    visible[TOPLINE] = True
    return ShoeState.SIDE, VisibleSide.OUTSIDE if weakest == INSIDE else VisibleSide.INSIDE, tuple(visible)


def grasp_yaw(heel_xy: NDArray[np.float64], toe_xy: NDArray[np.float64],
              reference: tuple[float, float] = (1.0, 0.0)) -> float:
    """Eq. 5: theta = atan2(H0T0 x HT, H0T0 . HT), the angle from the reference heading to heel->toe."""
    ht = np.asarray(toe_xy, float)[:2] - np.asarray(heel_xy, float)[:2]
    r = np.asarray(reference, float)
    cross = r[0] * ht[1] - r[1] * ht[0]
    return math.atan2(float(cross), float(r @ ht))


def shoe_position(toe: NDArray[np.float64], heel: NDArray[np.float64], table_z: float) -> NDArray[np.float64]:
    """Toe-heel midpoint on the table (the grasp position)."""
    mid = (np.asarray(toe, float) + np.asarray(heel, float)) / 2
    return np.array([mid[0], mid[1], table_z])


def section_size(points_xy: NDArray[np.float64], heights: NDArray[np.float64], yaw: float) -> tuple[float, float]:
    """W (extent across the heel->toe axis) and H (height above the table) of a shoe as it lies now.

    ``points_xy``: base-frame xy of the shoe's pixels, ``heights``: their heights above the table.
    Percentiles near the extremes keep single noisy pixels out but not the shoe's own extremes: the
    highest part (a top shoe's heel collar) covers a fraction of a percent of its pixels, and the
    widest (the sole's edge) is partly below the detection height. Pass heights without the camera's
    flying pixels (the pipeline drops them). On simulated frames H is then within 3 mm of the model's
    for top and side shoes (median), W 2-4 mm narrower; the 98th and 1-99th percentiles had been 10 mm
    and 8 mm short, which grasped top shoes 10 mm low.
    """
    pts = np.asarray(points_xy, float).reshape(-1, 2)
    h = np.asarray(heights, float).reshape(-1)
    h = h[np.isfinite(h)]
    if len(pts) < 10 or len(h) < 10:
        raise ValueError("section_size: too few shoe pixels to measure W and H")
    across = pts @ np.array([-math.sin(yaw), math.cos(yaw)])
    lo, hi = np.percentile(across, [0.25, 99.75])
    return float(hi - lo), float(np.percentile(h, 99.9))


def top_roll(across: NDArray[np.float64], heights: NDArray[np.float64], min_separation: float = 0.01) -> float:
    """Roll (rad) of a shoe near the top state: the slope of its upper's surface heights across it.

    ``across``: positions (m) of surface samples on the line between the side keypoints, measured to
    the left of heel->toe (+Y of the shoe), ``heights`` their heights; a positive roll raises +Y, as
    a rotation about +X does. The slope is the median of the pairwise slopes (Theil-Sen) of samples
    at least ``min_separation`` apart: the samples that land in the collar opening or on a curved
    flank are outvoted, where a two-point difference would take them at face value.
    """
    x = np.asarray(across, float).reshape(-1)
    z = np.asarray(heights, float).reshape(-1)
    if x.shape != z.shape:
        raise ValueError(f"top_roll: {x.size} positions but {z.size} heights")
    i, j = np.triu_indices(x.size, 1)
    dx = x[j] - x[i]
    far = np.abs(dx) >= min_separation
    if not far.any():
        raise ValueError(f"top_roll: no two samples {min_separation * 1000:.0f} mm apart across the shoe")
    return math.atan(float(np.median((z[j] - z[i])[far] / dx[far])))
