"""Box keypoints from its contour (paper, "Box Pose Estimation", after Dong et al. 2023).

A box seen from above (or with its lid, or a wall seen in perspective) has more than four contour
corners. Its four right-angle corners are the convex-hull points nearest to the four corners of the
minimum-area rectangle of the contour. From those corners (deprojected on the rim plane) follow the
box axes, its centre and size, and P_A (middle of the short rim at +X), P_B and P_C (middles of the
long rims at +Y and -Y), the convention of :meth:`domain.scene.BoxPlacement.keypoints`.

The box is symmetric under a half turn, so the sign of its X axis is a convention: X points along
the long side towards +x of the base frame (towards +y when the long side is across x).
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from domain.perceived import PerceivedBox


def box_corners(contour: NDArray[np.generic]) -> NDArray[np.float64]:
    """Four corner pixels (4 x 2, in the min-area rectangle's order) of a box contour (N x 2 or N x 1 x 2)."""
    pts = np.asarray(contour, np.float32).reshape(-1, 2)
    if len(pts) < 4:
        raise ValueError(f"box contour: need at least 4 points, got {len(pts)}")
    rect = cv2.boxPoints(cv2.minAreaRect(pts))
    hull = cv2.convexHull(pts).reshape(-1, 2)
    corners = []
    for c in rect:
        corners.append(hull[int(np.argmin(np.linalg.norm(hull - c, axis=1)))])
    return np.array(corners, float)


def box_from_rim_corners(corners: NDArray[np.float64], rim_height: float, table_z: float,
                         wall: float = 0.004) -> PerceivedBox:
    """The box from its four outer rim corners (4 x 3, base frame, in order around the rectangle).

    ``rim_height`` is the rim above the table; the inner size subtracts the wall thickness.
    """
    c = np.asarray(corners, float).reshape(4, 3)
    edges = [c[(i + 1) % 4] - c[i] for i in range(4)]
    lengths = [float(np.linalg.norm(e[:2])) for e in edges]
    # average the two opposite edges of each direction
    long_i = 0 if lengths[0] + lengths[2] >= lengths[1] + lengths[3] else 1
    ex = edges[long_i][:2] - edges[long_i + 2][:2]
    ey_len = (lengths[1 - long_i] + lengths[3 - long_i]) / 2
    ex_len = (lengths[long_i] + lengths[long_i + 2]) / 2
    x_axis = np.array([ex[0], ex[1], 0.0]) / max(float(np.linalg.norm(ex)), 1e-12)
    if x_axis[0] < -1e-9 or (abs(x_axis[0]) <= 1e-9 and x_axis[1] < 0):
        x_axis = -x_axis
    y_axis = np.cross([0.0, 0.0, 1.0], x_axis)
    centre_xy = c[:, :2].mean(axis=0)
    length, width = ex_len - 2 * wall, ey_len - 2 * wall
    if length <= 0 or width <= 0:
        raise ValueError(f"box: rim of {ex_len:.3f} x {ey_len:.3f} m is thinner than its walls")
    rim = np.array([centre_xy[0], centre_xy[1], table_z + rim_height])
    return PerceivedBox(p_a=rim + x_axis * length / 2, p_b=rim + y_axis * width / 2, p_c=rim - y_axis * width / 2,
                        center=np.array([centre_xy[0], centre_xy[1], table_z]), x_axis=x_axis, y_axis=y_axis,
                        size=(float(length), float(width), float(rim_height)))
