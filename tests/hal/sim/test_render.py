"""The simulated D415: aligned colour/depth, true table depth, raised objects, labels from the 3D scene."""

import dataclasses

import numpy as np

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
    shoe_keypoints_world,
)
from hal.sim.render import Renderer

SIZE = ShoeSize(0.281, 0.105, 0.125)


def _scene(state: ShoeState, side: VisibleSide | None) -> SceneSnapshot:
    box = BoxPlacement(DEFAULT_BOX_CENTER, 0.0, (0.33, 0.21, 0.12))
    pose = ShoePose.on_table(0.55, -0.2, 0.4, state, side, Handedness.LEFT)
    shoe = ShoeInScene("left", Handedness.LEFT, "sports", SIZE, pose, state, side)
    return SceneSnapshot(0.0, box, "standard", (shoe,))


def test_frames_are_aligned_and_depth_is_true_distance() -> None:
    r = Renderer(noise=False)
    color, depth, labels = r.render_labelled(_scene(ShoeState.TOP, None))
    assert color.shape == (480, 640, 3) and color.dtype == np.uint8
    assert depth.shape == (480, 640) and depth.dtype == np.uint16
    assert abs(int(depth[5, 5]) - 1000) <= 1  # the table 1.0 m below a camera looking straight down
    x, y, w, h = labels[0].bbox
    shoe_depth = depth[y:y + h, x:x + w]
    assert 1000 - int(shoe_depth.min()) > 0.8 * SIZE.height * 1000  # the upper stands ~H above the table
    # the box rim is seen at its height, its floor near the table
    box_px = r.project(np.array([[DEFAULT_BOX_CENTER[0], DEFAULT_BOX_CENTER[1], 0.0]]))[0].astype(int)
    assert abs(int(depth[box_px[1], box_px[0]]) - 997) <= 3  # the floor, 3 mm above the table


def test_labels_come_from_the_scene_keypoints() -> None:
    r = Renderer(noise=False)
    for state, side in ((ShoeState.TOP, None), (ShoeState.SIDE, VisibleSide.INSIDE),
                        (ShoeState.SIDE, VisibleSide.OUTSIDE), (ShoeState.BOTTOM, None)):
        _, depth, labels = r.render_labelled(_scene(state, side))
        label = labels[0]
        assert label.state is state and label.visible_side is side and label.in_view
        shoe = ShoeInScene("left", Handedness.LEFT, "sports", SIZE, label.pose, state, side)
        points, visible = shoe_keypoints_world(shoe)
        assert label.visible == visible
        assert np.allclose(label.keypoints, r.project(points))
        # the rendered shoe rests on the table: lying on its side it stands about its width high
        x, y, w, h = label.bbox
        top = 1000 - int(depth[y:y + h, x:x + w].min())
        expected = SIZE.height if state in (ShoeState.TOP, ShoeState.BOTTOM) else SIZE.width
        assert 0.5 * expected * 1000 < top < 1.15 * expected * 1000 + 5


def test_noise_holes_and_speed() -> None:
    r = Renderer(seed=3)
    scene = _scene(ShoeState.SIDE, VisibleSide.INSIDE)
    color, depth = r.render(scene)
    assert (depth == 0).any()  # holes
    table = depth[400:470, 20:200].astype(float)
    table = table[table > 0]
    assert 0.3 < table.std() < 5.0 and abs(table.mean() - 1000) < 5


def _pixels_of(color: np.ndarray, rgb: tuple[float, float, float], tol: float = 6.0) -> int:
    """How many pixels show a face of colour ``rgb`` lit from above (the renderer's Lambert gain)."""
    lit = np.array(rgb) * (0.55 + 0.45 / np.linalg.norm([0.3, -0.2, 1.0]))
    return int((np.abs(color.astype(float) - lit).max(axis=-1) < tol).sum())


def test_inside_and_outside_faces_differ_and_both_flanks_show_from_above() -> None:
    # the cues eq. s1 needs: the lateral face carries its mark, the medial one the arch, and from
    # above both flanks are drawn (a top-state shoe shows its inside and its outside)
    from hal.sim.render import STYLES, _mix, _scale

    style = STYLES["leather"]
    assert style.accent is not None
    r = Renderer(noise=False)

    def leather(state: ShoeState, side: VisibleSide | None) -> tuple[np.ndarray, int]:
        scene = _scene(state, side)
        shoe = dataclasses.replace(scene.shoes[0], shoe_type="leather")
        color, depth = r.render(dataclasses.replace(scene, shoes=(shoe,)))
        x, y, w, h = r.render_labelled(dataclasses.replace(scene, shoes=(shoe,)))[2][0].bbox
        raised = int((depth[y:y + h, x:x + w] < 995).sum())  # shoe pixels (table at 1000 mm)
        return color, raised

    outside_up, outside_area = leather(ShoeState.SIDE, VisibleSide.OUTSIDE)
    inside_up, inside_area = leather(ShoeState.SIDE, VisibleSide.INSIDE)
    assert _pixels_of(outside_up, style.accent) > 100
    assert _pixels_of(inside_up, style.accent) == 0
    # the arch: the medial face is cut away under it, the table shows through
    assert inside_area < 0.96 * outside_area, (inside_area, outside_area)
    top, _ = leather(ShoeState.TOP, None)
    assert _pixels_of(top, _mix(style.upper, style.accent, 0.6)) > 100  # lateral flank
    assert _pixels_of(top, _scale(style.upper, 0.85 * style.medial_shade)) > 100  # medial flank
