"""Tree files load; every kind of broken file is rejected with file, line and problem, before building."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import pytest

from trees.builder import build_tree
from trees.loader import TreeFileError, available_trees, load_tree

if TYPE_CHECKING:
    from tests.trees.conftest import TreeWriter

SHIPPED = ("high_heel", "leather", "sandal", "sports")





def problems(path: Path) -> list[tuple[int, str]]:
    with pytest.raises(TreeFileError) as info:
        load_tree(path)
    return [(p.line, p.text) for p in info.value.problems if p.file == str(path)]


def test_the_four_paper_types_are_shipped_and_build() -> None:
    assert available_trees() == SHIPPED
    for name in SHIPPED:
        spec = load_tree(name)
        assert spec.shoe_type == name
        assert build_tree(spec).name == "Safety guard"


def test_overrides_replace_parameters() -> None:
    assert load_tree("sports", overrides={"use_contact": False}).params.use_contact is False
    with pytest.raises(TreeFileError, match="override use_contact: expected true or false"):
        load_tree("sports", overrides={"use_contact": "no"})


def test_a_minimal_tree_loads(tmp_path: Path, write_tree: TreeWriter) -> None:
    path = write_tree("root:\n  perceive: {name: Look}\n")
    spec = load_tree(path)
    assert spec.root.kind == "perceive" and spec.root.args == {"name": "Look", "timeout_s": 10.0}


def test_unknown_behaviour_names_line_and_choices(tmp_path: Path, write_tree: TreeWriter) -> None:
    path = write_tree("root:\n  sequence:\n    name: S\n    memory: true\n    children:\n"
                           "      - perceve: {name: Look}\n")
    [(line, text)] = problems(path)
    assert line == 19 and text.startswith("unknown behaviour 'perceve' (known: ")


def test_missing_and_mistyped_arguments(tmp_path: Path, write_tree: TreeWriter) -> None:
    path = write_tree("root:\n  sequence:\n    name: S\n    children:\n"
                           "      - condition: {name: C, check: maybe}\n"
                           "      - skill: {name: K, skill: fly}\n"
                           "      - perceive: {name: P, timeout_s: soon, colour: red}\n")
    got = problems(path)
    assert (15, "sequence: missing argument 'memory' (resume the running child (true) or re-check earlier "
                "children every tick (false))") in got
    assert any(line == 18 and "condition.check: unknown 'maybe'" in text for line, text in got)
    assert any(line == 19 and "skill.skill: unknown 'fly'" in text for line, text in got)
    assert any(line == 20 and "perceive.timeout_s: expected float, got str 'soon'" in text for line, text in got)
    assert any(line == 20 and "perceive: unknown argument 'colour'" in text for line, text in got)


def test_parameter_problems(tmp_path: Path, write_tree: TreeWriter, tree_params: str) -> None:
    params = tree_params.replace("  grip_pressure: 0.8\n", "").replace("speed_scale: 1.0", "speed_scale: fast") \
        .replace("max_retries_per_step: 2", "max_retries_per_step: 2.5") + "  colour: red\n"
    path = write_tree("root: {perceive: {name: P}}\n", params=params)
    got = problems(path)
    assert (3, "params: missing parameter 'grip_pressure'") in got
    assert (6, "params.speed_scale: expected a number, got 'fast'") in got
    assert (9, "params.max_retries_per_step: expected an integer, got 2.5") in got
    assert any(line == 13 and text.startswith("params.colour: unknown parameter") for line, text in got)


def test_out_of_range_parameter(tmp_path: Path, write_tree: TreeWriter, tree_params: str) -> None:
    path = write_tree("root: {perceive: {name: P}}\n", params=tree_params.replace("0.8", "1.5"))
    assert problems(path) == [(6, "params.grip_pressure: 1.5 is outside 0.05..1.0")]


def test_unknown_unreachable_and_cyclic_subtrees(tmp_path: Path, write_tree: TreeWriter) -> None:
    body = ("root: {subtree: a}\nsubtrees:\n  a:\n    sequence:\n      name: A\n      memory: true\n"
            "      children:\n        - subtree: b\n        - subtree: nowhere\n"
            "  b: {inverter: {name: B, child: {subtree: a}}}\n  orphan: {perceive: {name: O}}\n")
    got = problems(write_tree(body))
    assert (23, "subtree cycle: a -> b -> a") in got
    assert any(line == 22 and text.startswith("unknown subtree 'nowhere'") for line, text in got)
    assert (24, "subtree 'orphan' is unreachable from the root") in got


def test_structure_problems(tmp_path: Path, write_tree: TreeWriter) -> None:
    body = ("root:\n  selector: {name: S, memory: false, children: []}\n"
            "subtrees:\n  x: {perceive: {name: P}, assess: {name: A}}\n")
    got = problems(write_tree(body + "shoe_type: again\n"))
    assert any(line == 15 and "expected a non-empty list of nodes" in text for line, text in got)
    assert any(line == 17 and "exactly one key" in text for line, text in got)
    assert (18, "tree file: duplicate key 'shoe_type'") in got


def test_invalid_yaml_and_include_problems(tmp_path: Path, write_tree: TreeWriter) -> None:
    bad = write_tree("root: {perceive: {name: P}\n")
    [(line, text)] = problems(bad)
    assert line == 15 and text.startswith("not valid YAML")
    (tmp_path / "lib.yaml").write_text("version: 1\ninclude: [t.yaml]\nsubtrees: {}\n")
    inc = write_tree("include: [lib.yaml, missing.yaml]\nroot: {perceive: {name: P}}\n")
    with pytest.raises(TreeFileError) as info:
        load_tree(inc)
    text = str(info.value)
    assert f"{tmp_path / 'lib.yaml'}:2: include cycle: t.yaml -> lib.yaml -> t.yaml" in text
    assert f"{inc}:14: include: missing.yaml does not exist next to t.yaml" in text


def test_unknown_tree_name_lists_the_shipped_ones() -> None:
    with pytest.raises(FileNotFoundError, match="shipped: high_heel, leather, sandal, sports"):
        load_tree("clogs")


def test_side_topple_is_optional_and_validated(tmp_path: Path, write_tree: TreeWriter, tree_params: str) -> None:
    """``side_topple`` may be left out (auto, the section decides); a bad value is named with its line."""
    assert load_tree(write_tree("root: {perceive: {name: P}}\n")).params.side_topple == "auto"
    assert load_tree("high_heel").params.side_topple == "slender"
    assert {load_tree(n).params.side_topple for n in ("sports", "leather", "sandal")} == {"paper"}
    path = write_tree("root: {perceive: {name: P}}\n", params=tree_params + "  side_topple: skinny\n")
    assert problems(path) == [(14, "params.side_topple: expected one of auto, paper, slender, got 'skinny'")]
    with pytest.raises(TreeFileError, match="override side_topple: expected one of auto, paper, slender"):
        load_tree("high_heel", overrides={"side_topple": 1})


def test_a_tree_file_that_is_not_text_is_named_with_the_problem(tmp_path: Path) -> None:
    path = tmp_path / "binary.yaml"
    path.write_bytes(b"\xff\xfe\x00 not text")
    with pytest.raises(TreeFileError, match=r"binary.yaml:0: not a text file \(UTF-8\): byte 0 cannot be decoded"):
        load_tree(path)
