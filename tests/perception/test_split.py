"""Two touching shoes parted by the footprint of the one that stayed where it lay."""

import numpy as np
import pytest

from domain.scene import Handedness, ShoeState, VisibleSide
from perception.detect import ShoeDetection
from perception.pipeline import Perceiver
from perception.split import FootprintMemory, split_by_footprint
from tests.perception.test_pipeline import _frame, _shoe


def rect(x0: int, y0: int, x1: int, y1: int) -> np.ndarray:
    mask = np.zeros((120, 200), bool)
    mask[y0:y1, x0:x1] = True
    return mask


STAYED = rect(20, 20, 120, 50)
MOVED_FROM = rect(20, 80, 120, 110)
MOVED_TO = rect(40, 50, 140, 80)  # rolled against the one that stayed


def test_the_blob_is_parted_along_the_footprint_of_the_shoe_that_stayed() -> None:
    parts = split_by_footprint(STAYED | MOVED_TO, [STAYED, MOVED_FROM], 500)
    assert parts is not None
    still, moved = parts
    assert (still & STAYED).sum() == STAYED.sum() and (still & MOVED_TO).sum() <= 100  # a pixel's rim at most
    assert (moved & MOVED_TO).sum() >= 0.9 * MOVED_TO.sum() and not (moved & STAYED).any()


def test_when_neither_moved_each_keeps_its_footprint() -> None:
    parts = split_by_footprint(STAYED | MOVED_TO, [STAYED, MOVED_TO], 500)
    assert parts is not None and (parts[1] & MOVED_TO).sum() >= 0.9 * MOVED_TO.sum()


def test_a_blob_no_earlier_footprint_explains_is_left_alone() -> None:
    assert split_by_footprint(MOVED_TO, [STAYED, MOVED_FROM], 500) is None  # neither lay there
    assert split_by_footprint(STAYED | rect(120, 20, 130, 50), [STAYED, MOVED_FROM], 500) is None  # a sliver beyond


def test_the_memory_keeps_only_frames_that_showed_the_pair() -> None:
    memory = FootprintMemory()
    merged = [ShoeDetection((20, 20, 120, 60), STAYED | MOVED_TO)]
    assert memory.split(merged, 500) == (merged, [])  # nothing remembered yet
    memory.remember([ShoeDetection((20, 20, 100, 30), STAYED), ShoeDetection((20, 80, 100, 30), MOVED_FROM)])
    memory.remember(merged)  # one blob: the footprints of the frame before still hold
    parted, notes = memory.split(merged, 500)
    assert len(parted) == 2 and len(notes) == 1
    in_box = [ShoeDetection((20, 20, 120, 60), STAYED | MOVED_TO, in_box=True)]
    assert memory.split(in_box, 500) == (in_box, [])  # the packed pair is the detector's to split


@pytest.fixture(scope="module")
def frames() -> tuple:
    side, out = ShoeState.SIDE, VisibleSide.OUTSIDE
    stays = _shoe("left", Handedness.LEFT, 0.40, -0.20, 0.0, side, out)
    apart = _shoe("right", Handedness.RIGHT, 0.42, 0.0, np.pi, side, out)
    touching = _shoe("right", Handedness.RIGHT, 0.42, -0.08, np.pi, side, out)  # rolled against it
    return _frame(stays, apart), _frame(stays, touching)


def alone_pose(perceiver: Perceiver, frame: object) -> float:
    """Where the shoe that stays was perceived in the frame before (its y, m)."""
    return min(s.position[1] for s in Perceiver(model=perceiver.model).perceive(frame).shoes)  # type: ignore[arg-type]


def test_the_pipeline_parts_touching_shoes_once_a_pair_was_started(frames: tuple) -> None:
    before, after = frames
    perceiver = Perceiver()
    alone = perceiver.perceive(after)
    assert not alone.ok and len(alone.shoes) < 2  # each frame alone: one blob, no pair
    perceiver.expect_pair(None)
    assert perceiver.perceive(before).ok
    parted = perceiver.perceive(after)
    assert len(parted.shoes) == 2 and any("parted" in n for n in parted.notes), parted.problems
    stayed = min(parted.shoes, key=lambda s: abs(s.position[1] - alone_pose(perceiver, before)))
    assert abs(stayed.position[1] - alone_pose(perceiver, before)) < 0.02  # the one that stayed, where it lay
