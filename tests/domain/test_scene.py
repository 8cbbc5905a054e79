"""Scene conventions: state rolls, classification and the keypoint visibility rule (eq. s1)."""

import numpy as np
import pytest

from domain.scene import (
    BoxPlacement,
    Handedness,
    ShoeInScene,
    ShoePose,
    ShoeSize,
    ShoeState,
    VisibleSide,
    classify_rotation,
    shoe_keypoints_world,
)

SIZE = ShoeSize(0.28, 0.10, 0.11)
CASES = [(ShoeState.TOP, None), (ShoeState.BOTTOM, None), (ShoeState.SIDE, VisibleSide.INSIDE),
         (ShoeState.SIDE, VisibleSide.OUTSIDE)]


@pytest.mark.parametrize("handedness", list(Handedness))
@pytest.mark.parametrize(("state", "side"), CASES)
def test_pose_on_table_classifies_back(handedness: Handedness, state: ShoeState, side: VisibleSide | None) -> None:
    pose = ShoePose.on_table(0.5, -0.1, 0.7, state, side, handedness)
    assert classify_rotation(np.array(pose.rotation), handedness) == (state, side)


@pytest.mark.parametrize(("state", "side", "expected"), [
    (ShoeState.TOP, None, (True, True, True, True, True)),
    (ShoeState.BOTTOM, None, (True, True, False, True, True)),
    (ShoeState.SIDE, VisibleSide.INSIDE, (True, True, True, False, True)),
    (ShoeState.SIDE, VisibleSide.OUTSIDE, (True, True, True, True, False)),
])
def test_visibility_follows_state_rule(state: ShoeState, side: VisibleSide | None,
                                       expected: tuple[bool, ...]) -> None:
    for handedness in Handedness:
        pose = ShoePose.on_table(0.5, 0.0, -1.2, state, side, handedness)
        shoe = ShoeInScene("left", handedness, "sports", SIZE, pose, state, side)
        points, visible = shoe_keypoints_world(shoe)
        assert visible == expected
        assert np.isclose(np.linalg.norm(points[0] - points[1]), SIZE.length)


def test_box_keypoints_lie_on_the_rim() -> None:
    box = BoxPlacement((0.5, 0.3, 0.0), np.pi / 2, (0.30, 0.22, 0.11))
    kp = box.keypoints()
    assert np.allclose(kp["P_B"], [0.5 - 0.11, 0.3, 0.11])
    assert np.allclose(kp["P_C"], [0.5 + 0.11, 0.3, 0.11])
    assert np.allclose(kp["P_A"], [0.5, 0.45, 0.11])
