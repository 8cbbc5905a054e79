"""Catalogue files: the paper's four types load with the paper's figures; bad files are rejected clearly."""

from pathlib import Path

import pytest

from domain.catalogue import CatalogueError, box_names, load_box, load_shoe, shoe_names
from domain.catalogue.loader import CATALOGUE_DIR

PAPER = {"sports": (0.281, 0.245, (0.300, 0.220, 0.110)), "high_heel": (0.255, 0.255, (0.300, 0.180, 0.090)),
         "leather": (0.290, 0.398, (0.330, 0.205, 0.115)), "sandal": (0.2665, 0.235, (0.315, 0.190, 0.110))}


@pytest.mark.parametrize("name", sorted(PAPER))
def test_paper_shoes_and_boxes(name: str) -> None:
    shoe = load_shoe(name)
    length, mass, box_size = PAPER[name]
    assert shoe.length == pytest.approx(length) and shoe.mass == pytest.approx(mass)
    assert load_box(shoe.default_box).size == pytest.approx(box_size)
    assert ("bottom" in shoe.stable_states) == (name in ("sports", "sandal"))
    assert shoe.size.width > 0.05 and shoe.size.height > 0.05 and shoe.size.length == pytest.approx(length)


def test_names_list_the_files() -> None:
    assert set(PAPER) <= set(shoe_names()) and set(PAPER) <= set(box_names())


GOOD = CATALOGUE_DIR / "shoes" / "sports.yaml"


@pytest.mark.parametrize(("old", "new", "key", "problem"), [
    ("mass_g: 245.0", "mass_g: heavy", "mass_g", "must be a number"),
    ("length_mm: 281.0\n", "", "length_mm", "missing"),
    ("sole_mass_fraction: 0.5", "sole_mass_fraction: 0.5\n  colour: red", "section.colour", "unknown key"),
    ("upper_mm: [[-49, 28], [49, 28], [45, 72], [30, 108], [-30, 108], [-45, 72]]",
     "upper_mm: [[-49, 28], [49, 28], [0, 40], [30, 108], [-30, 108]]", "section.upper_mm[0]", "convex"),
    ("friction: [0.9, 0.08]", "friction: 0.9", "material.sole.friction", "[mean, sd]"),
    ("stable_states: [top, side, bottom]", "stable_states: [top, upside]", "stable_states", "non-empty list"),
    ("default_box: sports", "default_box: crate", "default_box", "no box type"),
])
def test_bad_shoe_file_names_file_key_problem(tmp_path: Path, old: str, new: str, key: str, problem: str) -> None:
    text = GOOD.read_text()
    assert old in text
    bad = tmp_path / "bad.yaml"
    bad.write_text(text.replace(old, new))
    with pytest.raises(CatalogueError) as info:
        load_shoe(bad)
    message = str(info.value)
    assert str(bad) in message and f"'{key}'" in message and problem in message


def test_unknown_name_and_bad_box(tmp_path: Path) -> None:
    with pytest.raises(CatalogueError, match="catalogue names"):
        load_shoe("clog")
    bad = tmp_path / "box.yaml"
    bad.write_text("name: b\nsize_mm: [100, 200, 50]\nwall_mm: 4\n")
    with pytest.raises(CatalogueError, match="'size_mm'.*length"):
        load_box(bad)


def test_a_catalogue_file_that_is_not_text_is_named_with_the_problem(tmp_path: Path) -> None:
    path = tmp_path / "binary.yaml"
    path.write_bytes(b"\xff\xfe\x00 not text")
    with pytest.raises(CatalogueError, match=r"binary.yaml: key '\(file\)': not a text file \(UTF-8\)"):
        load_shoe(path)
