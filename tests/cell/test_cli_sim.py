"""`cell sim`: a person reads rounded numbers with their units; --json keeps the exact values."""

from __future__ import annotations

import json
import re
from pathlib import Path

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


def test_a_push_into_the_partner_shoves_it_and_draws_both_footprints(
        capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    out = tmp_path / "shove.png"
    assert main(["sim", "shove", "--shoe", "sports", "--gap", "20", "--json", "--out", str(out)]) == 0
    outcome = json.loads(capsys.readouterr().out)
    assert outcome["pushed_state"] == "side"
    assert outcome["shoved"]["shoe"] == "right" and outcome["shoved"]["moved_mm"] > 10  # pushed, not overlapped
    assert outcome["gap_after_mm"] > -4.0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_shove_far_from_the_partner_leaves_it_and_a_type_without_a_bottom_state_is_refused(
        capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sim", "shove", "--shoe", "sports", "--gap", "150"]) == 0
    assert "right not touched" in capsys.readouterr().out
    assert main(["sim", "shove", "--shoe", "leather"]) == 2
    assert "no stable bottom state" in capsys.readouterr().out
