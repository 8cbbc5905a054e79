"""A shoe type is data only (DESIGN.md): no library module, docstrings and comments included, names one.

The paper's four types live in data files (the catalogue's shoe and box files, the tree files, the paper's
tables); code that names one either special-cases it (a new type then silently behaves like none of them)
or picks it as a default (which belongs in domain/catalogue/catalogue.yaml). Words for a type in prose
count too: a docstring that says "the sports shoe" is knowledge of one type kept in code.
"""

import re
from pathlib import Path

import pytest

from domain.catalogue import paper_shoes

ROOT = Path(__file__).resolve().parents[2]
LIBRARY = ("cell", "behaviours", "domain", "hal", "perception", "skills", "trees")
"""The packages that make up the controller (scripts/ and tests/ may name the paper's types)."""


def _type_pattern() -> re.Pattern[str]:
    """The paper's type names as words, also spelt with a space or a hyphen and in the plural."""
    words = [re.escape(name).replace("_", "[ _-]?") + "s?" for name in paper_shoes()]
    return re.compile(r"(?<![A-Za-z0-9])(" + "|".join(words) + r")(?![A-Za-z0-9])", re.IGNORECASE)


def _occurrences(files: list[Path], pattern: re.Pattern[str]) -> list[str]:
    found = []
    for path in files:
        for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
            if pattern.search(line):
                found.append(f"{path.relative_to(ROOT)}:{number}: {line.strip()}")
    return found


def test_the_pattern_finds_every_spelling_and_nothing_else() -> None:
    pattern = _type_pattern()
    for text in ("sports", "'high_heel'", "High heels", "high-heel", "Leather", "sandals", "(sandal)"):
        assert pattern.search(text), text
    for text in ("supports", "sportswear", "heel", "leathery", "sandalwood", "high"):
        assert not pattern.search(text), text


@pytest.mark.parametrize("package", LIBRARY)
def test_no_shoe_type_name_in_library_code(package: str) -> None:
    files = sorted((ROOT / package).rglob("*.py"))
    assert files, f"no Python files under {package}/"
    found = _occurrences(files, _type_pattern())
    assert not found, (
        f"shoe type names in library code under {package}/ ({len(found)}); a type is data only. Move what "
        "differs per type into its catalogue shoe file (appearance, nominal size, physics) or its tree file, "
        "take a default from domain/catalogue/catalogue.yaml (default_shoe) or the paper's types from "
        "domain.catalogue.paper_shoes(), and word docstrings and comments for the property, not the type "
        "(e.g. 'a tall, narrow section' rather than 'the high heel'):\n  " + "\n  ".join(found))
