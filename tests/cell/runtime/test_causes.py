"""Each failed pair gets one cause, read from the words its summary ends with; packed pairs get none."""

from __future__ import annotations

from typing import Any

import pytest

from cell.runtime.causes import CAUSES, cause_markdown, cause_table, failure_cause


def _failed(failure: str, **extra: Any) -> dict[str, Any]:
    return {"success": False, "failure": failure, "shoe": "sports", "combo": "top+side", "seed": 9000, **extra}


@pytest.mark.parametrize(("failure", "cause"), [
    ("perception failed 3 times in a row: found 1 shoe (1 with a pose on the table, 0 in the box), expected 2",
     "detection"),
    ("perception failed 3 times in a row: no shoe found", "detection"),
    ("perception failed 3 times in a row: shoe at pixels (1, 2, 3, 4): toe or heel not found (confidence toe 0.10, "
     "heel 0.70)", "keypoints"),
    ("perception failed 3 times in a row: box not found", "box_not_found"),
    ("perception failed 3 times in a row: a shoe is partly out of view at pixels (0, 1, 2, 3) (no pose given)",
     "out_of_view"),
    ("perception failed 3 times in a row: colour image is black (camera covered, lights off or no image)",
     "perception_other"),
    ("expected a pair of shoes, perceived 1 on the table and 0 in the box", "detection"),
    ("push(bottom->outside) did not achieve its goal after 1 retries (now top+top)", "goal_missed"),
    ("the box holds side-inside, side-inside: a shoe in the box cannot be reoriented; it needs a hand", "box_state"),
    ("no step applies to top+top (with contact)", "no_step"),
    ("7 retries exceed the pair's limit", "budget"),
    ("12 steps without packing the pair", "budget"),
    ("the tree ended but the simulator's checks fail", "confirmed_wrongly"),
    ("the pair took longer than 600.0 s", "timeout"),
    ("interrupted: hold", "interrupted"),
    ("something nobody foresaw", "other"),
])
def test_each_way_of_failing_gets_its_cause(failure: str, cause: str) -> None:
    assert failure_cause(_failed(failure)) == cause
    assert cause in CAUSES


def test_a_packed_pair_has_no_cause() -> None:
    assert failure_cause({"success": True, "failure": None}) is None


def test_the_table_counts_failures_by_cause_with_an_example_each() -> None:
    summaries = [_failed("push(bottom->outside) did not achieve its goal after 1 retries (now top+top)"),
                 _failed("push(bottom->inside) did not achieve its goal after 1 retries (now top+top)", seed=9001),
                 _failed("perception failed 3 times in a row: box not found", seed=9002),
                 {"success": True, "failure": None}]
    rows = cause_table(summaries)
    assert [(r["cause"], r["pairs"]) for r in rows] == [("goal_missed", 2), ("box_not_found", 1)]
    assert rows[0]["share"] == pytest.approx(2 / 3) and "seed 9000" in rows[0]["example"]
    table = cause_markdown(rows)
    assert "| goal_missed | 2 | 67% |" in table and "| box_not_found | 1 | 33% |" in table
    assert cause_markdown([]) == "No pair failed."


def test_a_silent_misread_names_the_cause_of_a_pair_that_failed_later() -> None:
    misread = {"perception": 2, "kind": "side", "detail": "shoe at pixels (1, 2, 3, 4) read outside up, it is inside up"}
    box_state = "the box holds side-inside, side-inside: a shoe in the box cannot be reoriented; it needs a hand"
    summary = _failed(box_state, misreads=[misread], frames="failed/x/pair-000/perceive-02.png")
    assert failure_cause(summary) == "misread_side" and "misread_side" in CAUSES
    # a failure perception reported itself keeps its own cause: the tree knew
    assert failure_cause(_failed("perception failed 3 times in a row: box not found", misreads=[misread])) \
        == "box_not_found"
    row = cause_table([summary])[0]
    assert "perception 2: shoe at pixels (1, 2, 3, 4) read outside up" in row["example"]
    assert "([frames](failed/x/pair-000/perceive-02.png))" in cause_markdown([row])
