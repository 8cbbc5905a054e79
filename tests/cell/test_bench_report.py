"""`cell bench` on a tiny run writes the report, the results and the plot, and resumes."""

import json
from pathlib import Path

import pytest

from cell.bench.report import PACKING_COLUMNS
from cell.cli import main

pytestmark = pytest.mark.slow


def test_tiny_packing_run_writes_report_results_and_plot_then_resumes(tmp_path: Path) -> None:
    out = tmp_path / "bench"
    argv = ["bench", "packing", "--out", str(out), "--trials", "2", "--shoes", "sports",
            "--combos", "side+side-io", "--jobs", "1", "--no-progress"]
    assert main(argv) == 0

    report = (out / "report.md").read_text()
    assert "| combination | shoe | mode | n | success | 95% Wilson |" in report
    assert "Goal: closed-loop success >= 99%" in report
    rows = json.loads((out / "results.json").read_text())["packing"]
    assert {(r["combo"], r["mode"]) for r in rows} == {("side+side-io", "closed_loop"), ("side+side-io", "open_loop")}
    for row in rows:
        assert set(row) == set(PACKING_COLUMNS)
        assert row["trials"] == 2
        assert 0.0 <= row["wilson95"][0] <= row["success"] <= row["wilson95"][1] <= 1.0
    assert (out / "packing.png").stat().st_size > 1000

    lines = (out / "results.jsonl").read_text().splitlines()
    assert len(lines) == 4
    assert main(argv) == 0  # a rerun finds every trial done and runs none
    assert (out / "results.jsonl").read_text().splitlines() == lines
