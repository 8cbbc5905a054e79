"""Detection measured as the paper does: AP at IoU 0.5, and touching shoes counted as merged."""

from pathlib import Path

import numpy as np

from domain.scene import DEFAULT_BOX_CENTER, BoxPlacement, Handedness, SceneSnapshot, ShoeState, VisibleSide
from hal.sim.render import Renderer
from perception.dataset import CocoWriter, load_coco
from perception.detection_eval import evaluate_detection
from perception.synth import write_dataset
from tests.perception.test_pipeline import _shoe


def test_shoes_apart_are_found_as_the_paper_counts_it(tmp_path: Path) -> None:
    write_dataset(tmp_path, 8, seed=11)
    result = evaluate_detection(load_coco(tmp_path))
    assert result is not None and result["frames"] == 8 and result["labelled"] == 16
    assert result["ap50"] >= 0.85 and result["merged"] == 0
    assert result["ap50"] == result["precision"] * result["recall"]


def test_two_touching_shoes_count_as_one_merged_detection(tmp_path: Path) -> None:
    side, out = ShoeState.SIDE, VisibleSide.OUTSIDE
    shoes = (_shoe("left", Handedness.LEFT, 0.40, -0.20, 0.0, side, out),
             _shoe("right", Handedness.RIGHT, 0.42, -0.08, np.pi, side, out))  # rolled against each other
    renderer = Renderer(seed=3)
    snapshot = SceneSnapshot(0.0, BoxPlacement(DEFAULT_BOX_CENTER, 0.0, (0.33, 0.21, 0.12)), "standard", shoes)
    color, depth, labels = renderer.render_labelled(snapshot)
    writer = CocoWriter(tmp_path, renderer.intrinsics, renderer.world_T_camera)
    writer.add(color, depth, labels, snapshot)
    writer.close()
    result = evaluate_detection(load_coco(tmp_path))
    assert result is not None
    # the one box of both still overlaps one shoe's by half: that shoe counts found, the other missed
    assert (result["labelled"], result["detected"], result["merged"], result["missed"]) == (2, 1, 1, 1)
    assert result["ap50"] == 0.5


def test_a_set_without_depth_has_no_detection_figure(tmp_path: Path) -> None:
    write_dataset(tmp_path, 1, seed=12)
    for depth in (tmp_path / "depth").iterdir():
        depth.unlink()
    data = load_coco(tmp_path)
    data.samples = [type(s)(**{**s.__dict__, "depth_path": None}) for s in data.samples]
    assert evaluate_detection(data) is None
