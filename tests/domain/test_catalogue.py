"""Catalogue files: the paper's four types load with the paper's figures; bad files are rejected clearly."""

from pathlib import Path

import pytest

from domain.catalogue import (
    CatalogueError,
    box_names,
    default_shoe,
    load_box,
    load_index,
    load_shoe,
    paper_shoes,
    shoe_names,
)
from domain.catalogue.loader import CATALOGUE_DIR
from domain.scene import ShoeSize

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
    # a misspelt key is named as unknown, with the key meant, before its absence is reported
    ("mass_g: 245.0", "mass_gr: 245.0", "mass_gr", "unknown key; did you mean 'mass_g'?"),
    ("  toe: round\n", "", "appearance.toe", "missing"),
    ("  toe: round", "  toe: square", "appearance.toe", "must be one of round, pointed"),
    ("  toe: round", "  toes: round", "appearance.toes", "did you mean 'toe'?"),
    ("upper: [200, 60, 50]", "upper: [200, 60]", "appearance.colours_rgb.upper", "[red, green, blue]"),
    ("lining: [40, 40, 45]", "lining: [40, 40, 450]", "appearance.colours_rgb.lining", "in [0, 255]"),
    ("inside_shade: 0.92", "inside_shade: dark", "appearance.side_cue.inside_shade", "must be a number"),
    ("  collar_opening: [0.20, 0.11, 0.30]\n", "", "appearance.collar_opening", "exactly one of"),
    ("  laces: true", "  laces: true\n  straps: [0.3]", "appearance.collar_opening", "exactly one of"),
    ("heel_post: false", "heel_post: true", "appearance.heel_post", "needs heel: raised"),
    ("tread: true", "tread: yes please", "appearance.tread", "true or false"),
    ("nominal_size_mm: [281, 105, 125]", "nominal_size_mm: [281, 105]", "nominal_size_mm", "[length, width, height]"),
    ("nominal_size_mm: [281, 105, 125]", "nominal_size_mm: [250, 105, 125]", "nominal_size_mm", "of length_mm"),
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
    with pytest.raises(CatalogueError, match=r"'size_mm'.*length"):
        load_box(bad)


def test_a_catalogue_file_that_is_not_text_is_named_with_the_problem(tmp_path: Path) -> None:
    path = tmp_path / "binary.yaml"
    path.write_bytes(b"\xff\xfe\x00 not text")
    with pytest.raises(CatalogueError, match=r"binary.yaml: key '\(file\)': not a text file \(UTF-8\)"):
        load_shoe(path)


def test_a_shoe_file_without_appearance_or_nominal_size_names_the_missing_key(tmp_path: Path) -> None:
    # no consumer falls back to another type's look or size: the file is refused, naming what it lacks
    lines = GOOD.read_text().splitlines(keepends=True)
    start = next(i for i, line in enumerate(lines) if line.startswith("appearance:"))
    end = next(i for i in range(start + 1, len(lines)) if not lines[i].startswith(" "))
    bad = tmp_path / "plain.yaml"
    bad.write_text("".join(lines[:start] + lines[end:]))
    with pytest.raises(CatalogueError, match=rf"{bad}: key 'appearance': missing"):
        load_shoe(bad)
    bad.write_text("".join(line for line in lines if not line.startswith("nominal_size_mm")))
    with pytest.raises(CatalogueError, match=rf"{bad}: key 'nominal_size_mm': missing"):
        load_shoe(bad)


def test_appearance_and_nominal_size_are_read_from_the_file() -> None:
    sports, sandal, heel = load_shoe("sports"), load_shoe("sandal"), load_shoe("high_heel")
    # exactly the sizes synthetic scenes drew before they were data (the shipped weights learnt on them)
    assert sports.nominal_size == ShoeSize(0.281, 0.105, 0.125)
    assert sandal.nominal_size == ShoeSize(0.2665, 0.100, 0.075)
    assert heel.nominal_size == ShoeSize(0.255, 0.080, 0.130)
    assert load_shoe("leather").nominal_size == ShoeSize(0.290, 0.105, 0.115)
    assert sports.appearance.upper == (200, 60, 50) and sports.appearance.laces
    assert sandal.appearance.open_upper and sandal.appearance.collar_opening is None
    assert sandal.appearance.straps == (0.30, 0.62, 0.76)
    assert heel.appearance.pointed_toe and heel.appearance.raised_heel and heel.appearance.heel_post
    assert heel.appearance.outside_mark is None and sports.appearance.outside_mark == (245, 245, 240)


def test_a_default_box_path_is_relative_to_the_shoe_file(tmp_path: Path) -> None:
    (tmp_path / "crate.yaml").write_text("name: crate\nsize_mm: [320, 200, 120]\nwall_mm: 4\n")
    shoe_file = tmp_path / "clog.yaml"
    shoe_file.write_text(GOOD.read_text().replace("name: sports", "name: clog").replace(
        "default_box: sports", "default_box: crate.yaml"))
    model = load_shoe(shoe_file)
    assert Path(model.default_box) == tmp_path / "crate.yaml"
    assert load_box(model.default_box).name == "crate"


def test_the_index_names_the_default_and_the_paper_tables_the_paper_types() -> None:
    assert default_shoe() == load_index().default_shoe == "sports"  # `cell run --seed 2` still runs sports
    # the paper's order (synthetic scenes draw types in it, so a seed draws the scenes it always drew)
    assert paper_shoes() == ("sports", "high_heel", "leather", "sandal") and set(paper_shoes()) == set(PAPER)


@pytest.mark.parametrize(("text", "key", "problem"), [
    ("default_shoe: clog\n", "default_shoe", "no shoe type 'clog'"),
    ("default_shoe: [sports]\n", "default_shoe", "non-empty string"),
    ("default_shoes: sports\n", "default_shoes", "did you mean 'default_shoe'?"),
])
def test_a_bad_index_names_file_key_problem(tmp_path: Path, text: str, key: str, problem: str) -> None:
    path = tmp_path / "catalogue.yaml"
    path.write_text(text)
    with pytest.raises(CatalogueError) as info:
        load_index(path)
    assert str(path) in str(info.value) and f"'{key}'" in str(info.value) and problem in str(info.value)
