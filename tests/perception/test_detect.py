"""Depth detection where objects touch: a shoe against the box or on its rim, the packed pair nesting in it."""

import numpy as np
import pytest

from domain.scene import (
    DEFAULT_BOX_CENTER,
    BoxPlacement,
    Handedness,
    SceneSnapshot,
    ShoeInScene,
    ShoePose,
    ShoeState,
    VisibleSide,
    default_camera_pose,
)
from hal.messages import D415_COLOR_640x480, RgbdFrame
from hal.sim.render import Renderer
from perception.deproject import HeightMapper
from perception.detect import DepthDetector, Detections, masks_for_labels
from perception.synth import nominal_size

BOX = BoxPlacement(DEFAULT_BOX_CENTER, 0.0, (0.33, 0.21, 0.12))
CX, CY = DEFAULT_BOX_CENTER[:2]
SIZE = nominal_size("sports")


def _side(name: str, hand: Handedness, y: float, upper_towards: float, x_sign: float,
          in_box: bool = True) -> ShoeInScene:
    """A side shoe along the box with its sole at ``y``, its upper (Z) towards +y or -y, its X along +-x."""
    for yaw in (0.0, np.pi):
        for side in (VisibleSide.INSIDE, VisibleSide.OUTSIDE):
            pose = ShoePose.on_table(CX, y, yaw, ShoeState.SIDE, side, hand, z=0.003 if in_box else 0.0)
            if pose.z_axis[1] * upper_towards > 0.9 and pose.x_axis[0] * x_sign > 0.9:
                return ShoeInScene(name, hand, "sports", SIZE, pose, ShoeState.SIDE, side, in_box=in_box)
    raise AssertionError("no such pose")


PACKED = (_side("left", Handedness.LEFT, CY + 0.095, -1.0, 1.0),
          _side("right", Handedness.RIGHT, CY - 0.095, 1.0, -1.0))
"""Soles against the long walls, uppers meeting over the middle, X axes opposite: eqs. 6-9."""


def _on_table(name: str, hand: Handedness, x: float, y: float, yaw: float, state: ShoeState,
              side: VisibleSide | None = None, z: float = 0.0) -> ShoeInScene:
    return ShoeInScene(name, hand, "sports", SIZE, ShoePose.on_table(x, y, yaw, state, side, hand, z), state, side)


def _detect(*shoes: ShoeInScene) -> tuple[Detections, RgbdFrame, np.ndarray]:
    color, depth = Renderer(seed=3).render(SceneSnapshot(0.0, BOX, "standard", shoes))
    frame = RgbdFrame(color, depth, D415_COLOR_640x480)
    heights = HeightMapper(D415_COLOR_640x480, default_camera_pose(), 0.0).heights(depth)
    return DepthDetector(D415_COLOR_640x480, default_camera_pose()).detect(frame, heights), frame, heights


@pytest.fixture(scope="module")
def camera_y() -> float:
    """Image x pixel of the box's long centre line (the box's y axis runs along image x here)."""
    from perception.deproject import project

    return float(project(np.array([[CX, CY, 0.06]]), D415_COLOR_640x480, default_camera_pose())[0][0, 0])


def test_the_packed_pair_is_two_shoes_in_the_box(camera_y: float) -> None:
    det, _, _ = _detect(*PACKED)
    assert det.box is not None and not det.problems, det.problems
    assert [d.in_box for d in det.shoes] == [True, True]
    centres = sorted(d.bbox[0] + d.bbox[2] / 2 for d in det.shoes)
    assert centres[0] < camera_y < centres[1]  # one on each side of the centre line


def test_one_shoe_in_the_box_is_not_split() -> None:
    det, _, _ = _detect(PACKED[0], _on_table("right", Handedness.RIGHT, 0.40, -0.25, 0.4, ShoeState.TOP))
    assert det.box is not None and not det.problems, det.problems
    assert sorted(d.in_box for d in det.shoes) == [False, True]


def test_a_shoe_against_the_box_is_a_shoe_beside_the_box() -> None:
    """Toppled against the wall, its upper touching it: one blob with the box in depth."""
    wall_y = CY - BOX.size[1] / 2 - BOX.wall
    leaning = _side("right", Handedness.RIGHT, wall_y - SIZE.height, 1.0, 1.0, in_box=False)
    det, _, _ = _detect(leaning, _on_table("left", Handedness.LEFT, 0.40, -0.25, 0.4, ShoeState.TOP))
    assert det.box is not None and not det.box.touches_border
    assert len(det.shoes) == 2 and not any(d.in_box for d in det.shoes), det.problems
    assert not det.problems, det.problems


def test_a_shoe_on_the_rim_leaves_the_box_found() -> None:
    """A contact drop that stopped on the rim: the shoe's top, above the rim, is not taken for it."""
    rim_x = CX - BOX.size[0] / 2
    on_rim = _on_table("right", Handedness.RIGHT, rim_x, CY, np.pi / 2, ShoeState.TOP, z=BOX.size[2])
    det, _, _ = _detect(on_rim, _on_table("left", Handedness.LEFT, 0.40, -0.25, 0.4, ShoeState.TOP))
    assert det.box is not None
    assert abs(det.box.rim_height - BOX.size[2]) < 0.015


def test_training_masks_are_the_detections_but_never_one_blob_for_two_shoes() -> None:
    det, frame, heights = _detect(*PACKED)
    labels = Renderer(seed=3).render_labelled(SceneSnapshot(0.0, BOX, "standard", PACKED))[2]
    masks = masks_for_labels(DepthDetector(D415_COLOR_640x480, default_camera_pose()), frame, heights,
                             [lab.bbox for lab in labels])
    assert any(np.array_equal(m, d.mask) for m in masks for d in det.shoes)
    assert not np.array_equal(masks[0], masks[1])
    touching = (_on_table("left", Handedness.LEFT, 0.40, -0.25, 0.0, ShoeState.TOP),
                _on_table("right", Handedness.RIGHT, 0.40, -0.25 + SIZE.width - 0.01, 0.0, ShoeState.TOP))
    color, depth, labels = Renderer(seed=3).render_labelled(SceneSnapshot(0.0, BOX, "standard", touching))
    heights = HeightMapper(D415_COLOR_640x480, default_camera_pose(), 0.0).heights(depth)
    frame = RgbdFrame(color, depth, D415_COLOR_640x480)
    detector = DepthDetector(D415_COLOR_640x480, default_camera_pose())
    assert len(detector.detect(frame, heights).shoes) <= 1  # the pair is one blob
    masks = masks_for_labels(detector, frame, heights, [lab.bbox for lab in labels])
    assert not np.array_equal(masks[0], masks[1])  # each label gets its own part, not the shared blob
