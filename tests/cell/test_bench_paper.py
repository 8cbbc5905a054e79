"""The benchmark's view of the paper's figures: read from the shipped tables, in the report's shapes."""

import pytest

from cell.bench import paper
from domain.scene import COMBINATIONS


def test_the_packing_table_has_every_combination_and_the_papers_figures() -> None:
    assert paper.PACKING_COLUMNS == ("sandal", "sports", "leather", "high_heel")
    assert set(paper.PACKING_SUCCESS_OF_10) == set(COMBINATIONS)
    assert all(len(row) == len(paper.PACKING_COLUMNS) for row in paper.PACKING_SUCCESS_OF_10.values())
    assert paper.PACKING_SUCCESS_OF_10["side+side-same"] == (8, 8, 5, 2)  # the paper's Table: 2/10 high heels


def test_counts_and_reorientation_in_the_reports_shapes() -> None:
    assert set(paper.TOPPLING_COUNTS) == {"with_contact", "without_contact"}
    assert sum(paper.TOPPLING_COUNTS["with_contact"].values()) == 6  # the paper's totals: 6 with, 10 without
    assert sum(paper.TOPPLING_COUNTS["without_contact"].values()) == 10
    assert paper.TOPPLING_SUCCESS_OF_10["high_heel"] == {"bottom2side": None, "side2top": 1, "top2side": 9}
    assert paper.CONTACT_OFFSETS_MM == (5, 10, 15, 20, 25)
    assert all(len(row) == 5 for row in paper.CONTACT_FIRST_SHOE_OF_10.values())
    assert paper.CONTACT_SECOND_SHOE_PERCENT == {"sports": 90.0, "sandal": 96.0, "high_heel": None, "leather": None}
    assert paper.PERCEPTION["state_precision"] == {"top": 0.9565, "side": 0.9722, "bottom": 1.0}


def test_na_cells_are_none() -> None:
    assert paper.paper_packing_rate("bottom+bottom", "leather") is None
    assert paper.paper_packing_rate("top+side", "high_heel") == 0.9
    assert paper.paper_packing_rate("top+side", "ankle_boot") is None


def test_an_unknown_table_is_named() -> None:
    from domain.paper import table

    with pytest.raises(KeyError, match=r"no table 'nope'.*packing_success_of_10"):
        table("nope")
