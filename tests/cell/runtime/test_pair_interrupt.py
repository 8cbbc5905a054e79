"""A pair whose gate closes (an operator's hold or stop) ends at once with the running skill cancelled.

In process, real time, so the motion is still running when the gate closes: the tree is not ticked
again, the arm has halted when `pack_pair` returns, and the cut step is reported with its robot time.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from behaviours.world_model import StepRecord
from cell.runtime.pairs import PairHooks, pack_pair
from cell.station import DirectStation
from hal.robot import HOME_Q
from trees.loader import load_tree


@pytest.fixture
def station() -> Iterator[DirectStation]:
    s = DirectStation.create("sports", "sports", seed=2, time_scale=1.0)
    try:
        yield s
    finally:
        s.close()


def test_a_closed_gate_cancels_the_running_skill_before_another_tick(station: DirectStation) -> None:
    arm = station.station.arm
    events: list[str] = []
    steps: list[StepRecord] = []

    def gate() -> str | None:
        closed = arm.is_moving and "tick" in events  # the tree's first skill is moving the arm
        if closed:
            events.append("gate closed")
        return "hold" if closed or "gate closed" in events else None

    hooks = PairHooks(gate=gate, tick=lambda root: events.append("tick"), step=steps.append)
    summary = pack_pair(station, load_tree("sports"), "side+side-io", 2, hooks=hooks)
    assert events[-1] == "gate closed" and events.count("gate closed") == 1  # no tick after it closed
    assert not arm.is_moving and arm.last_motion is not None and arm.last_motion.outcome == "stopped"
    assert summary["interrupted"] == "hold" and summary["success"] is False
    assert [s.result for s in steps] == ["canceled"] and steps[0].robot_time_s > 0
    assert summary["steps"][-1]["result"] == "canceled" and summary["robot_time_s"] == pytest.approx(steps[0].robot_time_s, abs=1e-3)


def test_a_gate_closed_during_the_home_move_halts_it_and_the_pair_never_starts(station: DirectStation) -> None:
    arm = station.station.arm
    away = np.array(HOME_Q) + np.array([0.8, 0.0, 0.0, 0.0, 0.0, 0.0])
    station.station.arm._q = away  # the last pair left the arm away from home

    def gate() -> str | None:  # an operator's stop a little way into the move
        moved = float(np.max(np.abs(np.array(arm.read_state().q) - away)))
        return "stop" if arm.is_moving and moved > 0.1 else None

    summary = pack_pair(station, load_tree("sports"), "side+side-io", 2, hooks=PairHooks(gate=gate))
    assert summary["started"] is False and summary["interrupted"] == "stop" and summary["steps"] == []
    assert not arm.is_moving and arm.last_motion is not None and arm.last_motion.outcome == "stopped"
    q = np.array(arm.read_state().q)
    assert not np.allclose(q, HOME_Q, atol=1e-3) and not np.allclose(q, away, atol=1e-3)  # halted on the way
