"""The whole perception on rendered frames with the shipped weights, and the bad-input list."""

from dataclasses import replace
from types import SimpleNamespace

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
)
from hal.messages import D415_COLOR_640x480, RgbdFrame
from hal.sim.render import Renderer
from perception.evaluate import evaluate_synthetic
from perception.pipeline import RIM_CLEARANCE_M, SHIPPED_WEIGHTS, Perceiver, unseat_above_rim
from perception.synth import nominal_size

BOX = BoxPlacement(DEFAULT_BOX_CENTER, 0.0, (0.33, 0.21, 0.12))


@pytest.fixture(scope="module")
def perceiver() -> Perceiver:
    return Perceiver()


def _shoe(name: str, hand: Handedness, x: float, y: float, yaw: float, state: ShoeState,
          side: VisibleSide | None = None, shoe_type: str = "sports") -> ShoeInScene:
    return ShoeInScene(name, hand, shoe_type, nominal_size(shoe_type),
                       ShoePose.on_table(x, y, yaw, state, side, hand), state, side)


def _frame(*shoes: ShoeInScene, box: bool = True, seed: int = 0) -> RgbdFrame:
    r = Renderer(seed=seed)
    box_place = BOX if box else BoxPlacement((3.0, 3.0, 0.0), 0.0, (0.33, 0.21, 0.12))  # far out of view
    color, depth = r.render(SceneSnapshot(0.0, box_place, "standard", tuple(shoes)))
    return RgbdFrame(color, depth, D415_COLOR_640x480)


PAIR = (_shoe("left", Handedness.LEFT, 0.42, -0.28, 0.3, ShoeState.TOP),
        _shoe("right", Handedness.RIGHT, 0.66, -0.02, -2.0, ShoeState.SIDE, VisibleSide.OUTSIDE))


def test_weights_are_shipped_and_small() -> None:
    assert SHIPPED_WEIGHTS.is_file() and SHIPPED_WEIGHTS.stat().st_size < 20e6


def test_a_pair_and_the_box(perceiver: Perceiver) -> None:
    result = perceiver.perceive(_frame(*PAIR))
    assert result.ok, result.problems
    assert len(result.shoes) == 2 and result.box is not None
    for truth in PAIR:
        got = min(result.shoes, key=lambda s: np.linalg.norm(s.position[:2] - truth.pose.position[:2]))
        assert np.linalg.norm(got.position[:2] - np.array(truth.pose.position[:2])) < 0.045
        # state is not asserted per shoe here (test_shipped_weights_meet_a_floor... pins it on 24 shoes)
        yaw = np.arctan2(truth.pose.x_axis[1], truth.pose.x_axis[0])
        assert abs(np.cos(got.yaw - yaw) - 1.0) < 1 - np.cos(np.radians(8))
        assert abs(got.length - truth.size.length) < 0.03
    size = nominal_size("sports")
    nearest = [min(result.shoes, key=lambda s: np.linalg.norm(s.position[:2] - t.pose.position[:2])) for t in PAIR]
    top, side = nearest  # PAIR[0] lies in the top state, PAIR[1] on its side
    assert abs(top.width - size.width) < 0.02 and abs(top.height - size.height) < 0.02
    assert abs(side.width - size.height) < 0.03 and abs(side.height - size.width) < 0.02
    kp = BOX.keypoints()
    assert np.linalg.norm(result.box.p_a - kp["P_A"]) < 0.01
    assert np.linalg.norm(result.box.p_b - kp["P_B"]) < 0.01
    assert np.linalg.norm(result.box.p_c - kp["P_C"]) < 0.01


def test_shoe_in_the_box_is_reported_there(perceiver: Perceiver) -> None:
    inside = _shoe("left", Handedness.LEFT, DEFAULT_BOX_CENTER[0], DEFAULT_BOX_CENTER[1] + 0.03, 0.0,
                   ShoeState.SIDE, VisibleSide.OUTSIDE)
    result = perceiver.perceive(_frame(inside, PAIR[1]))
    assert result.ok, result.problems
    assert len(result.shoes) == 1 and len(result.shoes_in_box) == 1


def test_a_shoe_in_the_box_above_its_rim_is_not_packed(perceiver: Perceiver) -> None:
    """Resting on a wall after a contact drop caught the rim: the pair must not pass as packed, and the
    shoe is not lost either: it comes back as a shoe to place again."""
    inside = _shoe("left", Handedness.LEFT, DEFAULT_BOX_CENTER[0], DEFAULT_BOX_CENTER[1] + 0.03, 0.0,
                   ShoeState.SIDE, VisibleSide.OUTSIDE)
    result = perceiver.perceive(_frame(inside, PAIR[1]))
    assert result.box is not None and len(result.shoes_in_box) == 1
    lying = result.shoes_in_box[0]
    assert unseat_above_rim([lying], result.box) == ([lying], [], [])  # on the floor, below the rim
    rim = result.box.size[2]
    tilted = replace(lying, height=rim + RIM_CLEARANCE_M + 0.03)
    seated, unseated, (note,) = unseat_above_rim([lying, tilted], result.box)
    assert seated == [lying] and unseated == [tilted]  # given back to be placed again, not a packed shoe
    assert "50 mm above the rim" in note
    assert "not fully in the box" in note


class _BlindToEnds:
    """The network, but it finds no toe or heel (as on a slim shoe half hidden by the wall and its partner)."""

    def __init__(self, model: object) -> None:
        self.model = model
        self.size = model.size  # type: ignore[attr-defined]
        self.threshold = model.threshold  # type: ignore[attr-defined]

    def __call__(self, crops: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        kp, conf = self.model(crops)  # type: ignore[operator]
        conf = np.array(conf, copy=True)
        conf[:, [0, 1]] = 0.0  # toe, heel
        return kp, conf


def test_a_shoe_in_the_box_whose_ends_vanish_keeps_its_pose_while_it_lies_still() -> None:
    """Tracked from frame to frame (after expect_pair), a box shoe the network now misses keeps the pose of
    the last frame's shoe it lies within; moved, or perceived without the pair's track, it is a problem."""
    from domain.catalogue import load_shoe
    from perception.prior import ShoePrior

    inside = _shoe("left", Handedness.LEFT, DEFAULT_BOX_CENTER[0], DEFAULT_BOX_CENTER[1] + 0.03, 0.0,
                   ShoeState.SIDE, VisibleSide.OUTSIDE)
    frame = _frame(inside, PAIR[1])
    tracked = Perceiver()
    tracked.expect_pair(ShoePrior.from_model(load_shoe("sports")))
    first = tracked.perceive(frame)
    assert first.ok and len(first.shoes_in_box) == 1, first.problems
    tracked.model = _BlindToEnds(tracked.model)  # type: ignore[assignment]
    again = tracked.perceive(frame)
    assert len(again.shoes_in_box) == 1 and not any("in the box" in p for p in again.problems), again.problems
    assert again.shoes_in_box[0].state is first.shoes_in_box[0].state
    np.testing.assert_allclose(again.shoes_in_box[0].keypoints, first.shoes_in_box[0].keypoints)
    assert any("pose is kept" in n for n in again.notes)
    assert any("toe or heel not found" in p for p in again.problems)  # the table shoe has no such memory
    moved = replace(inside, pose=ShoePose.on_table(DEFAULT_BOX_CENTER[0], DEFAULT_BOX_CENTER[1] - 0.04, 0.0,
                                                   ShoeState.SIDE, VisibleSide.OUTSIDE, Handedness.LEFT))
    after_move = tracked.perceive(_frame(moved, PAIR[1]))
    assert not after_move.shoes_in_box and not after_move.ok
    untracked = Perceiver(model=tracked.model)  # type: ignore[arg-type]
    # Seen whole last frame, a sliver now (the wall and its partner hide the rest): the whole view's pose.
    import cv2

    sighted = Perceiver()
    sighted.expect_pair(ShoePrior.from_model(load_shoe("sports")))
    whole = sighted.perceive(frame)
    (mask, remembered), = sighted.box_shoes_seen
    sighted.box_shoes_seen = [(cv2.dilate(mask.astype(np.uint8), np.ones((41, 41), np.uint8)) > 0, remembered)]
    sliver = sighted.perceive(frame)
    assert any("of its last view" in n and "pose is kept" in n for n in sliver.notes), sliver.notes
    np.testing.assert_allclose(sliver.shoes_in_box[0].keypoints, whole.shoes_in_box[0].keypoints)
    alone = untracked.perceive(frame)
    assert not alone.shoes_in_box and any("toe or heel not found" in p for p in alone.problems)


def _problems(perceiver: Perceiver, frame: object) -> str:
    result = perceiver.perceive(frame)  # type: ignore[arg-type]
    assert not result.ok
    return " | ".join(result.problems)


def test_black_and_empty_frames(perceiver: Perceiver) -> None:
    good = _frame(*PAIR)
    black = RgbdFrame(np.zeros_like(good.color), good.depth, D415_COLOR_640x480)
    assert "black" in _problems(perceiver, black)
    empty = RgbdFrame(np.zeros_like(good.color), np.zeros_like(good.depth), D415_COLOR_640x480)
    text = _problems(perceiver, empty)
    assert "black" in text and "depth" in text


def test_depth_all_zero_or_nan(perceiver: Perceiver) -> None:
    good = _frame(*PAIR)
    zero = RgbdFrame(good.color, np.zeros_like(good.depth), D415_COLOR_640x480)
    assert "depth" in _problems(perceiver, zero)
    nan = SimpleNamespace(color=good.color, depth=np.full(good.depth.shape, np.nan), intrinsics=D415_COLOR_640x480,
                          stamp=0.0)
    result = perceiver.perceive(nan)  # type: ignore[arg-type]
    assert not result.ok and "depth" in " ".join(result.problems) and not result.shoes


def test_no_shoe_one_shoe_three_shoes(perceiver: Perceiver) -> None:
    assert "no shoe" in _problems(perceiver, _frame())
    one = perceiver.perceive(_frame(PAIR[0]))
    assert len(one.shoes) == 1 and "found 1 shoe" in " ".join(one.problems)
    third = _shoe("left2", Handedness.LEFT, 0.70, -0.32, 1.2, ShoeState.BOTTOM)
    three = perceiver.perceive(_frame(PAIR[0], PAIR[1], third))
    assert "found 3 shoes" in " ".join(three.problems)


def test_shoe_partly_out_of_view(perceiver: Perceiver) -> None:
    edge = _shoe("right", Handedness.RIGHT, 0.90, -0.2, 0.0, ShoeState.TOP)
    result = perceiver.perceive(_frame(PAIR[0], edge))
    text = " | ".join(result.problems)
    assert "partly out of view" in text
    assert len(result.shoes) == 1  # no pose is made up for the cut-off shoe


def test_box_not_found(perceiver: Perceiver) -> None:
    result = perceiver.perceive(_frame(*PAIR, box=False))
    assert result.box is None and "box not found" in " | ".join(result.problems)
    assert len(result.shoes) == 2


def test_wrong_frame_size(perceiver: Perceiver) -> None:
    small = SimpleNamespace(color=np.zeros((240, 320, 3), np.uint8), depth=np.zeros((240, 320), np.uint16),
                            stamp=0.0)
    assert "320x240" in _problems(perceiver, small)


@pytest.mark.slow
def test_shipped_weights_meet_a_floor_on_held_out_frames() -> None:
    # the floor (state precision above 0.9) on 30 held-out frames (60 shoes, 13 top), where the
    # shipped weights reach state accuracy 0.97, precision 0.92 / 1.0 / 0.92, inside/outside 0.97,
    # keypoint error 0.026, yaw 0.9 deg (12 frames held 3 top shoes: one miss was 0.75);
    # a broken crop, decode, state rule, renderer or weights file, or weights that got worse, fail here
    report = evaluate_synthetic(30, seed=4242)
    assert report["state_accuracy"] > 0.9
    precision = report["state_precision"]
    assert all(precision[s] is not None and precision[s] > 0.9 for s in ("top", "side", "bottom")), precision
    assert report["visible_side_accuracy"] > 0.9
    assert report["yaw_error_deg"] < 2.5
    assert report["keypoint_error"] < 0.03
