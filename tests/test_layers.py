"""Imports point downward only (README "Layout"): each package may import only the layers below it."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("domain", "hal", "perception", "skills", "behaviours", "trees", "cell")

FORBIDDEN: dict[str, set[str]] = {
    "domain": {"hal", "perception", "skills", "behaviours", "trees", "cell", "tests", "scripts"},
    "hal": {"perception", "skills", "behaviours", "trees", "cell", "tests", "scripts"},
    "perception": {"skills", "behaviours", "trees", "cell", "tests", "scripts"},
    "skills": {"perception", "behaviours", "trees", "cell", "tests", "scripts"},
    "behaviours": {"trees", "cell", "tests", "scripts"},
    "trees": {"cell", "tests", "scripts"},
    "cell": {"tests", "scripts"},
}


def imported_packages(path: Path) -> set[tuple[str, int]]:
    """Top-level package and line of every absolute import in one module."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    found: set[tuple[str, int]] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found |= {(alias.name.split(".")[0], node.lineno) for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add((node.module.split(".")[0], node.lineno))
    return found


@pytest.mark.parametrize("package", PACKAGES)
def test_a_package_imports_only_the_layers_below_it(package: str) -> None:
    offences = [
        f"{path.relative_to(ROOT)}:{line} imports {name}"
        for path in sorted((ROOT / package).rglob("*.py"))
        for name, line in imported_packages(path)
        if name in FORBIDDEN[package]
    ]
    assert not offences, "\n".join(offences)


def test_scripts_do_not_import_tests() -> None:
    offences = [
        f"{path.relative_to(ROOT)}:{line}"
        for path in sorted((ROOT / "scripts").glob("*.py"))
        for name, line in imported_packages(path)
        if name == "tests"
    ]
    assert not offences, "\n".join(offences)
