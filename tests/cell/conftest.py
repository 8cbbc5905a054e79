"""Fixtures of the cell tests: playing the operator of a runtime, and the layout of a pair's JSON summary."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

import pytest

from cell.runtime.controller import CellRuntime
from cell.runtime.packml import State


def _is_vector(value: Any) -> bool:
    return isinstance(value, list) and len(value) == 3 and all(isinstance(v, float) for v in value)


def _assert_design_layout(summary: dict[str, Any]) -> None:
    """The JSON object of DESIGN.md "Command line", field by field."""
    required = {"success", "combo", "shoe", "toppling_count", "retries", "robot_time_s", "wall_time_s", "steps",
                "failure", "final"}
    assert required <= set(summary)
    assert isinstance(summary["success"], bool) and isinstance(summary["toppling_count"], int)
    assert isinstance(summary["retries"], int) and summary["robot_time_s"] >= 0 and summary["wall_time_s"] > 0
    assert summary["failure"] is None if summary["success"] else isinstance(summary["failure"], str)
    assert all({"skill", "result"} <= set(step) and isinstance(step["skill"], str) for step in summary["steps"])
    final = summary["final"]
    assert set(final) == {"box", "shoes", "checks"}
    assert set(final["box"]) == {"center", "size", "x_axis"} and all(_is_vector(v) for v in final["box"].values())
    assert len(final["shoes"]) == 2
    for shoe in final["shoes"]:
        assert {"position", "x_axis", "z_axis", "state", "visible_side", "in_box"} <= set(shoe)
        assert all(_is_vector(shoe[k]) for k in ("position", "x_axis", "z_axis"))
        assert shoe["state"] in ("top", "side", "bottom") and shoe["visible_side"] in ("inside", "outside", None)
        assert isinstance(shoe["in_box"], bool)
    assert set(final["checks"]) == {"both_side", "inside_outside", "first_z_opposite_box_y", "x_axes_opposite",
                                    "both_in_box", "packed"}


def _operate(runtime: CellRuntime, pairs: int, combo: str, seed: int,
             on_wait: Callable[[State], bool], timeout: float = 30.0) -> list[dict[str, Any]]:
    """Run the runtime waiting for commands (auto=False) and play the operator: reset and start, then
    ``on_wait(state)`` in Held/Suspended/Aborted (True when it acted). Returns the summaries."""
    result: list[list[dict[str, Any]]] = []
    worker = threading.Thread(target=lambda: result.append(runtime.run(pairs, combo, seed)), daemon=True)
    worker.start()
    machine = runtime.machine
    deadline = time.monotonic() + timeout
    while worker.is_alive() and time.monotonic() < deadline:
        state = machine.state
        if state is State.STOPPED:
            machine.command("reset")
        elif state is State.IDLE:
            machine.command("start")
        elif state in (State.HELD, State.SUSPENDED, State.ABORTED) and on_wait(state):
            pass
        time.sleep(0.005)
    worker.join(timeout=5.0)
    assert not worker.is_alive() and result, f"the run did not end within {timeout} s (state {machine.state})"
    return result[0]


@pytest.fixture
def assert_design_layout() -> Callable[[dict[str, Any]], None]:
    """``assert_design_layout(summary)``: the JSON object of DESIGN.md "Command line", field by field."""
    return _assert_design_layout


@pytest.fixture
def operate() -> Callable[..., list[dict[str, Any]]]:
    """``operate(runtime, pairs, combo, seed, on_wait, timeout=30.0)``: run the runtime waiting for commands
    and play its operator; returns the pair summaries."""
    return _operate
