"""Eq. s1 on hand-made confidences, eq. 5 on hand-made keypoints, W/H and roll."""

import math

import numpy as np
import pytest

from domain.scene import ShoeState, VisibleSide
from perception.geometry import classify_state, grasp_yaw, section_size, shoe_position, top_roll

# order: toe, heel, topline, outside, inside


@pytest.mark.parametrize(("conf", "state", "side"), [
    ((0.9, 0.9, 0.8, 0.7, 0.9), ShoeState.TOP, None),
    ((0.9, 0.9, 0.1, 0.7, 0.9), ShoeState.BOTTOM, None),
    ((0.9, 0.9, 0.8, 0.1, 0.9), ShoeState.SIDE, VisibleSide.INSIDE),
    ((0.9, 0.9, 0.8, 0.9, 0.2), ShoeState.SIDE, VisibleSide.OUTSIDE),
    # two hidden: the least confident decides
    ((0.9, 0.9, 0.3, 0.05, 0.9), ShoeState.SIDE, VisibleSide.INSIDE),
    ((0.9, 0.9, 0.02, 0.3, 0.9), ShoeState.BOTTOM, None),
])
def test_state_rule(conf: tuple[float, ...], state: ShoeState, side: VisibleSide | None) -> None:
    got_state, got_side, visible = classify_state(conf, threshold=0.5)
    assert (got_state, got_side) == (state, side)
    seen = [c >= 0.5 for c in conf]
    if state is ShoeState.SIDE:
        seen[2] = True  # on its side the collar faces across, in view, however faint its map
    assert visible == tuple(seen)


def test_threshold_moves_the_decision() -> None:
    conf = (0.9, 0.9, 0.45, 0.9, 0.9)
    assert classify_state(conf, 0.5)[0] is ShoeState.BOTTOM
    assert classify_state(conf, 0.4)[0] is ShoeState.TOP


# toe, heel, topline, outside, inside in pixels of a shoe 200 px long
APART = np.array([[200, 100], [0, 100], [60, 100], [100, 135], [100, 65]])  # on opposite flanks
ONE_SPOT = np.array([[200, 100], [0, 100], [60, 80], [100, 102], [103, 100]])  # both at the face centre


@pytest.mark.parametrize(("conf", "kp", "state", "side"), [
    # both side maps fire strongly on one face: only one can be a keypoint, the stronger one
    ((0.9, 0.9, 0.8, 0.6, 0.7), ONE_SPOT, ShoeState.SIDE, VisibleSide.INSIDE),
    ((0.9, 0.9, 0.8, 0.7, 0.6), ONE_SPOT, ShoeState.SIDE, VisibleSide.OUTSIDE),
    # one side map weak but the peaks on opposite flanks: both seen, the topline decides
    ((0.9, 0.9, 0.8, 0.3, 0.7), APART, ShoeState.TOP, None),
    ((0.9, 0.9, 0.2, 0.1, 0.7), APART, ShoeState.BOTTOM, None),
])
def test_where_the_side_peaks_lie_decides_whether_both_are_seen(conf: tuple[float, ...], kp: np.ndarray,
                                                                 state: ShoeState, side: VisibleSide | None) -> None:
    assert classify_state(conf, 0.5)[:2] != (state, side)  # confidences alone get these wrong
    got_state, got_side, visible = classify_state(conf, 0.5, kp)
    assert (got_state, got_side) == (state, side)
    assert visible[3] != visible[4] if state is ShoeState.SIDE else visible[3] and visible[4]


def test_state_rule_rejects_wrong_length() -> None:
    with pytest.raises(ValueError, match="5 values"):
        classify_state((0.9, 0.9))


@pytest.mark.parametrize("yaw_deg", [0.0, 30.0, 90.0, 135.0, -45.0, -170.0, 180.0])
def test_eq5_yaw_from_heel_and_toe(yaw_deg: float) -> None:
    yaw = math.radians(yaw_deg)
    heel = np.array([0.5, -0.1])
    toe = heel + 0.28 * np.array([math.cos(yaw), math.sin(yaw)])
    got = grasp_yaw(heel, toe)
    assert math.isclose(math.cos(got - yaw), 1.0, abs_tol=1e-9)
    # against a rotated reference heading the angle is measured from that heading
    assert math.isclose(math.cos(grasp_yaw(heel, toe, (0.0, 1.0)) - (yaw - math.pi / 2)), 1.0, abs_tol=1e-9)


def test_position_is_the_toe_heel_midpoint_on_the_table() -> None:
    p = shoe_position(np.array([0.7, 0.1, 0.05]), np.array([0.4, -0.1, 0.04]), table_z=0.01)
    assert np.allclose(p, [0.55, 0.0, 0.01])


def test_section_size_of_a_box_shaped_cloud() -> None:
    rng = np.random.default_rng(0)
    yaw = math.radians(40)
    local = np.column_stack([rng.uniform(-0.14, 0.14, 4000), rng.uniform(-0.05, 0.05, 4000)])
    c, s = math.cos(yaw), math.sin(yaw)
    world = local @ np.array([[c, s], [-s, c]]) + [0.5, -0.2]
    heights = rng.uniform(0.0, 0.11, 4000)
    w, h = section_size(world, heights, yaw)
    assert w == pytest.approx(0.10, abs=0.004)
    assert h == pytest.approx(0.11, abs=0.004)
    with pytest.raises(ValueError):
        section_size(world[:3], heights[:3], yaw)


def test_roll_is_the_robust_slope_across_the_shoe() -> None:
    # a shoe rolled 3 deg (its +Y side up) on a domed upper with a collar dip: the two-point
    # difference is thrown by the dip, the pairwise-median slope is not
    across = np.linspace(-0.04, 0.04, 15)
    heights = 0.09 - 8.0 * across ** 2 + math.tan(math.radians(3.0)) * across
    heights[9] -= 0.03  # one sample in the collar opening
    assert math.degrees(top_roll(across, heights)) == pytest.approx(3.0, abs=0.6)
    assert math.degrees(top_roll(across, heights[::-1])) == pytest.approx(-3.0, abs=0.6)  # -Y side up
    with pytest.raises(ValueError, match="no two samples"):
        top_roll(np.array([0.0, 0.005]), np.array([0.1, 0.1]))
    with pytest.raises(ValueError, match="2 positions but 3 heights"):
        top_roll(np.zeros(2), np.zeros(3))
