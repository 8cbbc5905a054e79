"""`cell run --pairs N` tells a person on a terminal how far along the run is, and says nothing of it with --json."""

from __future__ import annotations

import io
import json

import pytest

from cell.cli import main
from cell.tools.progress import PairProgress


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


class Clock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def test_each_pair_adds_where_the_run_stands() -> None:
    out, clock = Terminal(), Clock()
    progress = PairProgress(3, out, clock=clock)
    clock.now += 30
    assert progress.pair_ended({"success": True, "robot_time_s": 14.0}) == \
        "[1/3] 1 packed, 0 not; robot 14.0 s per pair; 30 s so far, about 60 s left"
    clock.now += 150
    assert progress.pair_ended({"success": False, "robot_time_s": 6.0}) == \
        "[2/3] 1 packed, 1 not; robot 10.0 s per pair; 3 min so far, about 90 s left"
    clock.now += 30
    assert progress.pair_ended({"success": True, "robot_time_s": 10.0}) == \
        "[3/3] 2 packed, 1 not; robot 10.0 s per pair; 4 min so far"
    assert out.getvalue().count("\n") == 3


def test_silent_off_a_terminal_with_json_or_for_one_pair() -> None:
    assert not PairProgress.for_terminal(5, io.StringIO(), json_output=False).enabled
    assert not PairProgress.for_terminal(5, Terminal(), json_output=True).enabled
    assert not PairProgress.for_terminal(1, Terminal(), json_output=False).enabled
    quiet = PairProgress(5, Terminal(), enabled=False)
    assert quiet.pair_ended({"success": True, "robot_time_s": 1.0}) is None and quiet.out.getvalue() == ""


@pytest.mark.slow
@pytest.mark.parametrize("as_json", [False, True])
def test_cell_run_prints_progress_on_a_terminal_only_without_json(monkeypatch: pytest.MonkeyPatch,
                                                                   as_json: bool) -> None:
    stdout, stderr = Terminal(), Terminal()
    monkeypatch.setattr("sys.stdout", stdout)
    monkeypatch.setattr("sys.stderr", stderr)
    code = main(["run", "--in-process", "--perception", "oracle", "--seed", "2", "--combo", "side+bottom",
                 "--pairs", "2", "--no-log", *(["--json"] if as_json else [])])
    assert code == 0
    lines = [line for line in (stdout.getvalue() + stderr.getvalue()).splitlines() if line.startswith("[")]
    if as_json:
        assert lines == []
        assert [json.loads(line)["success"] for line in stdout.getvalue().splitlines()] == [True, True]
    else:
        assert [line.split(" ", 1)[0] for line in lines] == ["[1/2]", "[2/2]"]
        assert lines[-1].startswith("[2/2] 2 packed, 0 not; robot ")
