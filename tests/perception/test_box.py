"""Box corners from a contour with extra (lid / visible wall) corners, and the box pose from them."""

import cv2
import numpy as np
import pytest

from domain.scene import BoxPlacement
from perception.box import box_corners, box_from_rim_corners


def _contour(poly: np.ndarray) -> np.ndarray:
    img = np.zeros((400, 500), np.uint8)
    cv2.fillPoly(img, [poly.astype(np.int32)], 255)
    contours, _ = cv2.findContours(img, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    return max(contours, key=cv2.contourArea)


@pytest.mark.parametrize("angle", [0.0, 17.0, -35.0])
def test_corners_of_a_rectangle_with_a_lid(angle: float) -> None:
    rect = np.array([[100, 100], [340, 100], [340, 260], [100, 260]], float)
    # the lid (or a wall seen in perspective) adds a strip narrower than the long side: 6 hull corners
    lid = np.array([[125, 260], [315, 260], [300, 285], [140, 285]], float)
    c = rect.mean(axis=0)
    a = np.radians(angle)
    rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    rect_r, lid_r = (rect - c) @ rot.T + c, (lid - c) @ rot.T + c
    img = np.zeros((400, 500), np.uint8)
    cv2.fillPoly(img, [np.round(rect_r).astype(np.int32)], 255)
    cv2.fillPoly(img, [np.round(lid_r).astype(np.int32)], 255)
    contours, _ = cv2.findContours(img, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    contour = max(contours, key=cv2.contourArea)
    hull = cv2.convexHull(contour)
    assert len(cv2.approxPolyDP(hull, 3, True)) >= 6  # more than four corners, as in the paper
    corners = box_corners(contour)
    for true in rect_r:
        assert np.min(np.linalg.norm(corners - true, axis=1)) < 3.0
    # a plain rectangle gives its own corners
    plain = box_corners(_contour(rect_r))
    for true in rect_r:
        assert np.min(np.linalg.norm(plain - true, axis=1)) < 3.0


@pytest.mark.parametrize("yaw", [0.0, 0.3, -0.4, np.pi / 2 - 0.1])
def test_box_pose_matches_box_placement_keypoints(yaw: float) -> None:
    box = BoxPlacement((0.55, 0.27, 0.0), yaw, (0.33, 0.21, 0.12), wall=0.004)
    hl, hw = box.size[0] / 2 + box.wall, box.size[1] / 2 + box.wall
    c = np.array(box.center) + [0, 0, box.size[2]]
    corners = np.array([c + box.x_axis * sx * hl + box.y_axis * sy * hw for sx, sy in
                        ((-1, -1), (1, -1), (1, 1), (-1, 1))])
    got = box_from_rim_corners(corners[[2, 3, 0, 1]], box.size[2], 0.0, wall=0.004)
    truth = box.keypoints()
    assert np.allclose(got.p_a, truth["P_A"], atol=1e-9)
    assert np.allclose(got.p_b, truth["P_B"], atol=1e-9)
    assert np.allclose(got.p_c, truth["P_C"], atol=1e-9)
    assert np.allclose(got.size, box.size, atol=1e-9)
    assert np.allclose(got.center, box.center, atol=1e-9)


def test_too_few_points() -> None:
    with pytest.raises(ValueError):
        box_corners(np.array([[0, 0], [1, 1]]))
