"""Every skill of skills/registry.py is reachable from a tree file: the loader accepts it, the tree runs its leaf,
and `cell tree show` lists it; one name per skill from the tree file to the plan and the step record."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

import pytest

from behaviours import decisions
from behaviours.actions import SkillAction
from cell.commands import tree as tree_command
from skills.registry import SKILLS, Kind, Selection, Stage
from trees.builder import build_tree
from trees.loader import TreeFileError, load_tree
from trees.registry import default_registry

if TYPE_CHECKING:
    from tests.trees.conftest import TreeWriter



def tree_naming(write_tree: TreeWriter, skill: str) -> Path:
    return write_tree(f"root:\n  skill: {{name: Run it, skill: {skill}}}\n", name=f"{skill}.yaml")


def run_cli(argv: list[str]) -> int:
    parser = argparse.ArgumentParser()
    tree_command.add_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(argv)
    return int(args.func(args))


@pytest.mark.parametrize("name", list(SKILLS))
def test_the_loader_accepts_every_registered_skill_and_builds_its_leaf(name: str, write_tree: TreeWriter) -> None:
    spec = load_tree(tree_naming(write_tree, name))
    leaf = build_tree(spec)
    assert isinstance(leaf, SkillAction) and leaf.skill == name


def test_the_loader_refuses_a_name_outside_the_registry_and_lists_every_registered_one(write_tree: TreeWriter) -> None:
    with pytest.raises(TreeFileError) as info:
        load_tree(tree_naming(write_tree, "pick_and_place_first"))  # the planner's old name is no skill name
    (problem,) = info.value.problems
    assert problem.line == 15 and "skill.skill: unknown 'pick_and_place_first'" in problem.text
    known = problem.text.split("(known: ")[1].rstrip(")").split(", ")
    assert known == list(SKILLS)


def test_the_skill_leaf_takes_exactly_the_registry_and_the_decisions_know_every_entry() -> None:
    assert default_registry().node_types["skill"].args["skill"].choices == tuple(SKILLS)
    assert tuple(SKILLS) == decisions.SKILLS
    assert {n for n, s in SKILLS.items() if s.kind is Kind.REORIENTATION} == decisions.TOPPLING_SKILLS
    assert {n for n, s in SKILLS.items() if s.selection is not Selection.NONE} == decisions.SHOE_SKILLS


def test_cell_tree_show_lists_every_registered_skill_with_its_stage(capsys: pytest.CaptureFixture[str]) -> None:
    assert run_cli(["tree", "show", "sports"]) == 0
    lines = capsys.readouterr().out.splitlines()
    listed = {line.split()[2].rstrip(":"): line for line in lines if line.startswith("#  ")}
    assert set(listed) == set(SKILLS)
    for name, spec in SKILLS.items():
        assert f" {spec.stage}, {spec.kind} " in listed[name]
        assert listed[name].startswith("#  * "), f"the sports tree uses {name}"  # go_home via give_up_safely


def test_a_tree_that_names_one_skill_is_shown_using_only_it(capsys: pytest.CaptureFixture[str],
                                                            write_tree: TreeWriter) -> None:
    assert run_cli(["tree", "show", str(tree_naming(write_tree, "topple_top"))]) == 0
    used = [line for line in capsys.readouterr().out.splitlines() if line.startswith("#  * ")]
    assert used == ["#  * " + SKILLS["topple_top"].describe()]


def test_every_stage_the_progress_prints_comes_from_the_registry() -> None:
    from cell.runtime.pairs import STAGES

    assert {name: str(spec.stage) for name, spec in SKILLS.items()} == STAGES
    assert {STAGES[n] for n in ("push", "topple_side", "topple_top")} == {str(Stage.PRE_PLACEMENT)}
    assert {STAGES[n] for n in ("place_first", "place_second", "contact_place")} == {str(Stage.PLACEMENT)}
