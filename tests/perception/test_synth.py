"""Synthetic scenes draw each type at its catalogue nominal size, and only types the catalogue describes."""

from pathlib import Path

import numpy as np
import pytest

from domain.catalogue import CatalogueError, paper_shoes
from domain.catalogue.loader import CATALOGUE_DIR
from domain.scene import Handedness, ShoeState
from perception.synth import nominal_size, random_shoe, random_snapshot


def _shoe(rng: np.random.Generator, shoe_type: str, scale: float = 1.0):  # type: ignore[no-untyped-def]
    return random_shoe(rng, "left", Handedness.LEFT, shoe_type, scale, (0.5, -0.2), 0.0, ShoeState.TOP, None,
                       0.0, 0.0)


def test_a_shoe_is_drawn_at_the_nominal_size_of_its_file(tmp_path: Path) -> None:
    text = (CATALOGUE_DIR / "shoes" / "sports.yaml").read_text()
    old = "nominal_size_mm: [281, 105, 125]"
    assert old in text
    path = tmp_path / "wide.yaml"
    path.write_text(text.replace("name: sports", "name: wide").replace(old, "nominal_size_mm: [283, 140, 90]"))
    rng = np.random.default_rng(0)
    for _ in range(20):
        shoe = _shoe(rng, str(path), scale=1.0)
        assert shoe.size.length == pytest.approx(0.283)
        assert 0.95 * 0.140 <= shoe.size.width <= 1.05 * 0.140
        assert 0.92 * 0.090 <= shoe.size.height <= 1.08 * 0.090


def test_the_paper_types_keep_the_sizes_the_shipped_weights_were_trained_at() -> None:
    trained_at = {"sports": (0.281, 0.105, 0.125), "high_heel": (0.255, 0.080, 0.130),
                  "leather": (0.290, 0.105, 0.115), "sandal": (0.2665, 0.100, 0.075)}
    assert set(paper_shoes()) == set(trained_at)
    for name, size in trained_at.items():
        got = nominal_size(name)
        assert (got.length, got.width, got.height) == pytest.approx(size), name


def test_a_type_the_catalogue_lacks_is_an_error_not_another_types_size() -> None:
    with pytest.raises(CatalogueError, match=r"ankle_boot\.yaml: key '\(file\)': no such shoe file"):
        _shoe(np.random.default_rng(0), "ankle_boot")


def test_random_scenes_draw_the_paper_types_by_default() -> None:
    rng = np.random.default_rng(3)
    seen = {random_snapshot(rng).shoes[0].shoe_type for _ in range(40)}
    assert seen == set(paper_shoes())
