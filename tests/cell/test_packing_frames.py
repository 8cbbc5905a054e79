"""Training frames from simulated packing: every perception of a pair, rendered with its labels."""

from pathlib import Path

import pytest

from cell.tools.packing_frames import write_packing_frames
from perception.dataset import load_coco


def test_packed_pairs_give_labelled_frames_with_shoes_in_the_box(tmp_path: Path) -> None:
    path, frames = write_packing_frames(tmp_path / "pack", pairs=2, seed=5, shoes=("sports",))
    dataset = load_coco(path.parent)
    assert frames >= 4  # a perception before each step and one to confirm the pair
    assert len({s.image_path for s in dataset.samples}) == frames
    in_box = [s for s in dataset.samples if s.attributes["in_box"]]
    assert len(in_box) >= 3  # the first shoe placed, then both of the packed pair
    assert all(s.state is not None and s.image_path.is_file() and s.depth_path is not None for s in dataset.samples)


def test_no_pairs_is_an_error(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="pairs: need at least one"):
        write_packing_frames(tmp_path / "none", pairs=0)
