"""`cell sim`: a person reads rounded numbers with their units; --json keeps the exact values."""

from __future__ import annotations

import json
import re

import pytest

from cell.cli import main


def test_a_topple_is_described_in_words_rounded_with_units(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sim", "topple", "--from", "bottom", "--shoe", "sports"]) == 0
    line = capsys.readouterr().out.strip()
    assert re.fullmatch(r"sports, topple from bottom: side-\w+-up \(side state\) on the table, rolled -?\d+\.\d deg, "
                        r"(settled|still moving) after \d+\.\d\d s", line), line


def test_json_keeps_the_exact_outcome(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sim", "drop", "--shoe", "leather", "--json"]) == 0
    outcome = json.loads(capsys.readouterr().out)
    assert outcome["placement"] in ("table", "in_box", "on_edge", "fell_off")
    assert isinstance(outcome["roll_deg"], float) and isinstance(outcome["time_s"], float)
