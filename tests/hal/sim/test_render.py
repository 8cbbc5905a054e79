"""The simulated D415: aligned colour/depth, true table depth, raised objects, labels from the 3D scene."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from domain.catalogue import CatalogueError, ShoeModel, load_shoe
from domain.catalogue.loader import CATALOGUE_DIR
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
    _, depth = r.render(scene)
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
    from hal.sim.render import _mix, _scale

    style = load_shoe("leather").appearance
    assert style.outside_mark is not None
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
    assert _pixels_of(outside_up, style.outside_mark) > 100
    assert _pixels_of(inside_up, style.outside_mark) == 0
    # the arch: the medial face is cut away under it, the table shows through
    assert inside_area < 0.96 * outside_area, (inside_area, outside_area)
    top, _ = leather(ShoeState.TOP, None)
    assert _pixels_of(top, _mix(style.upper, style.outside_mark, 0.6)) > 100  # lateral flank
    assert _pixels_of(top, _scale(style.upper, 0.85 * style.inside_shade)) > 100  # medial flank


def _copy_of(tmp_path: Path, type_name: str, new_name: str, replace: tuple[str, str] | None = None) -> Path:
    """A catalogue shoe file saved as another type (optionally with one text replaced), beside its box."""
    text = (CATALOGUE_DIR / "shoes" / f"{type_name}.yaml").read_text()
    text = text.replace(f"name: {type_name}\n", f"name: {new_name}\n", 1)
    if replace is not None:
        assert replace[0] in text
        text = text.replace(*replace)
    path = tmp_path / f"{new_name}.yaml"
    path.write_text(text)
    return path


def _drawn(shoes: list[ShoeModel], shoe_type: str, state: ShoeState = ShoeState.TOP) -> np.ndarray:
    """The test scene with one ``shoe_type`` shoe, drawn by a fresh renderer (the box colour is drawn from
    the renderer's stream even without noise, so every comparison starts the stream anew)."""
    scene = _scene(state, None if state is not ShoeState.SIDE else VisibleSide.OUTSIDE)
    shoe = dataclasses.replace(scene.shoes[0], shoe_type=shoe_type)
    color, _ = Renderer(noise=False, shoes=shoes).render(dataclasses.replace(scene, shoes=(shoe,)))
    return color


def test_the_renderer_draws_a_type_from_the_appearance_in_its_model(tmp_path: Path) -> None:
    # a type known only from its own file is drawn with that file's colours, not the catalogue's
    blue = _copy_of(tmp_path, "sports", "blue_runner", ("upper: [200, 60, 50]", "upper: [30, 60, 220]"))
    model = load_shoe(blue)
    assert model.appearance.upper == (30.0, 60.0, 220.0)
    blue_image = _drawn([model], "blue_runner")
    red_image = _drawn([model], "sports")
    assert _pixels_of(blue_image, model.appearance.upper) > 200
    assert _pixels_of(red_image, model.appearance.upper) == 0
    assert _pixels_of(red_image, load_shoe("sports").appearance.upper) > 200
    assert ((blue_image != red_image).any(axis=-1)).sum() > 200


def test_same_appearance_draws_the_same_pixels_whatever_the_type_is_called(tmp_path: Path) -> None:
    # what is drawn depends on the data only, never on the type's name
    for type_name in ("high_heel", "sandal"):
        model = load_shoe(_copy_of(tmp_path, type_name, f"renamed_{type_name}"))
        for state in (ShoeState.TOP, ShoeState.SIDE, ShoeState.BOTTOM):
            assert np.array_equal(_drawn([model], model.name, state), _drawn([], type_name, state))


def test_a_type_the_renderer_cannot_find_is_an_error_naming_the_file_not_another_type() -> None:
    with pytest.raises(CatalogueError) as info:
        _drawn([], "ankle_boot")
    message = str(info.value)
    assert "ankle_boot.yaml" in message and "no such shoe file" in message and "Renderer(shoes=" in message


@pytest.mark.parametrize(("old", "new"), [
    ("toe: round", "toe: pointed"),
    ("heel_post: false", "heel_post: true\n  heel: raised"),
    ("tread: true", "tread: false"),
    ("laces: true", "laces: false"),
    ("inside_shade: 0.92", "inside_shade: 0.7"),
])
def test_every_appearance_key_changes_the_drawing(tmp_path: Path, old: str, new: str) -> None:
    text = (CATALOGUE_DIR / "shoes" / "sports.yaml").read_text()
    if "heel: raised" in new:
        text = text.replace("  heel: flat\n", "")
    text = text.replace("name: sports\n", "name: variant\n").replace(old, new)
    path = tmp_path / "variant.yaml"
    path.write_text(text)
    variant = [load_shoe(path)]
    changed = any(not np.array_equal(_drawn(variant, "variant", state), _drawn([], "sports", state))
                  for state in (ShoeState.TOP, ShoeState.SIDE, ShoeState.BOTTOM))
    assert changed, f"{old!r} -> {new!r} drew the same pixels"


def _table_and_box_colours(color: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean colour of a table patch (top left corner) and of the box floor's centre, RGB."""
    r = Renderer(noise=False)
    cx, cy = r.project(np.array([[DEFAULT_BOX_CENTER[0], DEFAULT_BOX_CENTER[1], 0.0]]))[0].astype(int)
    return color[5:45, 5:45].reshape(-1, 3).mean(axis=0), color[cy - 5:cy + 5, cx - 5:cx + 5].reshape(-1, 3).mean(axis=0)


def test_a_station_looks_the_same_all_through_a_run_and_training_scenes_do_not() -> None:
    scene = _scene(ShoeState.TOP, None)
    station = Renderer(seed=4, look="station")
    first, again = (_table_and_box_colours(station.render(scene)[0]) for _ in range(2))
    for a, b in zip(first, again, strict=True):
        assert np.abs(a - b).max() < 4.0  # only the sensor's noise differs
    training = Renderer(seed=4, look="frame")
    looks = [_table_and_box_colours(training.render(scene)[0]) for _ in range(4)]
    assert max(np.abs(looks[0][0] - other[0]).max() for other in looks[1:]) > 10.0  # a new table per frame
    assert Renderer(seed=5, look="station").look != station.look  # another station, another look


def test_an_unknown_look_is_refused() -> None:
    with pytest.raises(ValueError, match="look 'daily'"):
        Renderer(look="daily")
