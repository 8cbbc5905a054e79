"""Oracle perception: ground truth through the visibility rule (eq. s1), pose and section size."""

from __future__ import annotations

import math

import numpy as np
import pytest

from domain.scene import (
    DEFAULT_BOX_CENTER,
    BoxPlacement,
    Handedness,
    SceneSnapshot,
    ShoeInScene,
    ShoePose,
    ShoeSize,
    ShoeState,
    VisibleSide,
)
from perception.oracle import oracle_perception, state_from_visibility

SIZE = ShoeSize(0.28, 0.10, 0.12)
BOX = BoxPlacement(DEFAULT_BOX_CENTER, 0.0, (0.30, 0.22, 0.11))


def _shoe(
    state: ShoeState,
    side: VisibleSide | None,
    hand: Handedness,
    yaw: float = 0.4,
    in_box: bool = False,
    held: bool = False,
) -> ShoeInScene:
    pose = ShoePose.on_table(0.5, -0.2, yaw, state, side, hand)
    return ShoeInScene(hand.value, hand, "sports", SIZE, pose, state, side, in_box=in_box, held=held)


@pytest.mark.parametrize("hand", list(Handedness))
@pytest.mark.parametrize(
    ("state", "side"),
    [
        (ShoeState.TOP, None),
        (ShoeState.BOTTOM, None),
        (ShoeState.SIDE, VisibleSide.INSIDE),
        (ShoeState.SIDE, VisibleSide.OUTSIDE),
    ],
)
def test_state_side_pose_and_size(hand: Handedness, state: ShoeState, side: VisibleSide | None) -> None:
    per = oracle_perception(SceneSnapshot(0.0, BOX, "sports", (_shoe(state, side, hand),)))
    (shoe,) = per.shoes
    assert (shoe.state, shoe.visible_side) == (state, side)
    assert shoe.yaw == pytest.approx(0.4)
    assert shoe.length == pytest.approx(0.28)
    # As it lies now: on its side the section is H (0.12) across and W (0.10) up; else W across, H up.
    across, up = (0.12, 0.10) if state is ShoeState.SIDE else (0.10, 0.12)
    assert (shoe.width, shoe.height) == (pytest.approx(across), pytest.approx(up))
    assert np.allclose(shoe.position, (shoe.keypoint("toe") + shoe.keypoint("heel")) / 2)


def test_eq_s1_by_flags() -> None:
    assert state_from_visibility((True,) * 5) == (ShoeState.TOP, None)
    assert state_from_visibility((True, True, False, True, True)) == (ShoeState.BOTTOM, None)
    assert state_from_visibility((True, True, True, False, True)) == (ShoeState.SIDE, VisibleSide.INSIDE)
    assert state_from_visibility((True, True, True, True, False)) == (ShoeState.SIDE, VisibleSide.OUTSIDE)
    with pytest.raises(ValueError, match="5 visibility flags"):
        state_from_visibility((True, True))


def test_box_in_box_held_and_noise() -> None:
    shoes = (
        _shoe(ShoeState.TOP, None, Handedness.LEFT),
        _shoe(ShoeState.SIDE, VisibleSide.INSIDE, Handedness.RIGHT, in_box=True),
    )
    per = oracle_perception(SceneSnapshot(0.0, BOX, "sports", shoes))
    assert len(per.shoes) == 1 and len(per.shoes_in_box) == 1 and per.ok
    assert np.allclose(per.box.p_b, BOX.keypoints()["P_B"]) and per.box.size == BOX.size
    held = oracle_perception(
        SceneSnapshot(0.0, BOX, "sports", (_shoe(ShoeState.TOP, None, Handedness.LEFT, held=True),))
    )
    assert held.shoes == () and held.shoes_in_box == ()
    a = oracle_perception(SceneSnapshot(0.0, BOX, "sports", shoes[:1]), noise_m=0.003, seed=5).shoes[0]
    b = oracle_perception(SceneSnapshot(0.0, BOX, "sports", shoes[:1]), noise_m=0.003, seed=5).shoes[0]
    exact = per.shoes[0]
    assert np.array_equal(a.keypoints, b.keypoints)
    err = np.linalg.norm(a.keypoints - exact.keypoints, axis=1)
    assert 0.0 < err.max() < 0.02 and not math.isclose(a.yaw, exact.yaw)
    with pytest.raises(ValueError, match="noise_m"):
        oracle_perception(SceneSnapshot(0.0, BOX, "sports", shoes), noise_m=-1.0)
