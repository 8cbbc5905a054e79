"""Calibration API: the paper's figures as the shipped tables have them, rates, table and gap."""

import pytest

from cell.bench import calibration as cal


def test_the_papers_figures_are_read_from_the_shipped_tables() -> None:
    assert cal.PAPER_SHOES == ("sports", "high_heel", "leather", "sandal")
    assert cal.PAPER_TOPPLING_OF_10["sandal"] == {"bottom2side": 8, "side2top": 10, "top2side": 10}
    assert cal.PAPER_CONTACT_OFFSETS_MM == (5, 10, 15, 20, 25)
    for shoe, row in cal.PAPER_CONTACT_FIRST_OF_10.items():  # each total is its row's mean, as the paper has it
        assert 10 * sum(row) / len(row) == cal.PAPER_CONTACT_FIRST_TOTAL_PERCENT[shoe]
    assert cal.PAPER_CONTACT_SECOND_TOTAL_PERCENT["sports"] == 90
    assert "figure" in str(cal.PAPER_CONTACT_SECOND_TOTAL_PERCENT["leather"])


def test_rates_are_fractions_and_repeat_per_seed() -> None:
    a = cal.toppling_rate("sandal", "top2side", 3, seed=5)
    assert 0.0 <= a <= 1.0 and a == cal.toppling_rate("sandal", "top2side", 3, seed=5)
    b = cal.contact_rate("sports", 10, True, 3, seed=5)
    assert 0.0 <= b <= 1.0 and b == cal.contact_rate("sports", 10, True, 3, seed=5)


def test_bad_arguments_are_named() -> None:
    with pytest.raises(ValueError, match="paths"):
        cal.toppling_rate("sports", "side2top", 3, 0, paths="dice")
    with pytest.raises(ValueError, match="transition"):
        cal.toppling_rate("sports", "side2bottom", 3, 0)
    with pytest.raises(ValueError, match="trials"):
        cal.contact_rate("sports", 10, False, 0, 0)
    with pytest.raises(ValueError, match="scored"):
        cal.mean_abs_gap([])


def test_table_rows_and_gap() -> None:
    rows = cal.calibration_table(1, seed=0, shoes=("high_heel",))
    kinds = [r["kind"] for r in rows]
    assert kinds.count("toppling") == 3 and kinds.count("contact_first") == 5
    bottom = next(r for r in rows if r["cell"] == "bottom2side")
    assert bottom["sim"] is None and not bottom["scored"]  # no stable bottom state
    second = rows[-1]
    assert second["kind"] == "contact_second_total" and second["paper"] is None and "figure" in second["note"]
    scored = [r for r in rows if r["scored"]]
    assert len(scored) == 2 + 5
    expected = sum(abs(r["sim"] - r["paper"]) for r in scored) / len(scored)  # type: ignore[operator]
    assert cal.mean_abs_gap(rows) == pytest.approx(expected)
    assert "high_heel side2top" in cal.format_table(rows)
    ours = [r for r in rows if r["kind"] == "toppling_skills"]
    assert [(r["cell"], r["paper"], r["scored"]) for r in ours] == [("side2top", None, False)]
    assert "high_heel side2top (skills/)" in cal.format_table(rows)


def test_the_slender_rotation_skills_command_tips_a_high_heel_where_the_papers_falls_back() -> None:
    """The same physics, two commanded motions: the paper's primitive from the side mostly lets the
    high heel fall back (paper 1/10); the slender rotation (onto the flat face, deeper, further) tips it."""
    from cell.bench import experiments as ex
    from domain.catalogue import load_shoe
    from skills.params import SIDE_TOPPLE, SLENDER_SIDE_TOPPLE

    assert ex.commanded_side_rotation(load_shoe("high_heel")) == SLENDER_SIDE_TOPPLE
    for other in ("sports", "leather", "sandal"):
        assert ex.commanded_side_rotation(load_shoe(other)) == SIDE_TOPPLE
    for paths in cal.PATHS:
        paper = cal.toppling_rate("high_heel", "side2top", 12, seed=0, paths=paths)
        ours = cal.toppling_rate("high_heel", "side2top", 12, seed=0, side=SLENDER_SIDE_TOPPLE, paths=paths)
        assert paper <= 0.3 and ours >= 0.5, (paths, paper, ours)


@pytest.mark.slow
def test_paper_findings_hold_in_the_simulator() -> None:
    """High-heel side -> top is by far the hardest toppling transition; sports and sandals succeed more
    often as second shoe than as first (a few trials per cell: a coarse check, the script measures)."""
    table = cal.PAPER_TOPPLING_OF_10
    cells = [(shoe, t) for shoe, row in table.items() for t, n in row.items() if n is not None]
    rates = {(shoe, t): cal.toppling_rate(shoe, t, 12, seed=0) for shoe, t in cells}
    hardest = rates.pop(("high_heel", "side2top"))
    assert hardest <= 0.3 and hardest + 0.3 < min(rates.values()), (hardest, rates)
    for shoe in ("sports", "sandal"):
        first = sum(cal.contact_rate(shoe, o, False, 8, seed=0) for o in cal.PAPER_CONTACT_OFFSETS_MM)
        second = sum(cal.contact_rate(shoe, o, True, 8, seed=0) for o in cal.PAPER_CONTACT_OFFSETS_MM)
        assert second > first, (shoe, first, second)


def test_a_shoe_file_path_is_compared_with_the_paper_by_its_type_name() -> None:
    from domain.catalogue import load_shoe

    by_name = cal.calibration_table(1, seed=3, shoes=("sandal",))
    by_path = cal.calibration_table(1, seed=3, shoes=(load_shoe("sandal").file,))
    assert by_path == by_name
    path = load_shoe("sandal").file
    assert cal.toppling_rate(path, "bottom2side", 2, 3) == cal.toppling_rate("sandal", "bottom2side", 2, 3)
