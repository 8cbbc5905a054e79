"""Bounded soak: 200 simulated pairs with random faults at a fixed seed; every cycle in the log, a known end state."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pytest

from cell.faults import CATALOGUE, CameraCheckedOracle, FaultInjector, FaultRequest
from cell.runtime.controller import CellRuntime
from cell.runtime.packml import CellStateMachine, State
from cell.runtime.production_log import ProductionLog
from cell.station import DirectStation
from trees.loader import load_tree

if TYPE_CHECKING:
    from collections.abc import Callable
    from typing import Any

pytestmark = pytest.mark.slow

PAIRS = 200
"""The issue's size; about 0.25 s per pair on this 2-core machine (half of it rendering the camera frame each
perception checks, the rest the skills' planning, the simulated arm and the section physics)."""
HANG_S = 2.5 * PAIRS
"""A hang guard, not a timing: ten times what the soak takes on an idle 2-core machine (about 50 s), so a
loaded machine does not fail it while a hung cell still does. The test's own pytest timeout is above it."""
SOAK_FAULTS = [name for name, kind in CATALOGUE.items()
               if not kind.needs_zenoh and name not in ("link_drop", "camera_stall")]
"""Every fault the in-process station can take (link_drop is device_killed with a 2 s wait and camera_stall a
capture that hangs its whole 5 s timeout: both tested alone)."""


@pytest.mark.timeout(HANG_S + 120)
def test_a_soak_of_pairs_with_random_faults_logs_every_cycle_and_ends_complete(
        tmp_path: Path, operate: Callable[..., list[dict[str, Any]]]) -> None:
    rng = np.random.default_rng(8)
    plan = [[FaultRequest(str(rng.choice(SOAK_FAULTS)))] if rng.random() < 0.6 else [] for _ in range(PAIRS)]
    station = DirectStation.create("sports", "sports", seed=8)
    station.perception = CameraCheckedOracle(station.camera, station.perception)  # type: ignore[assignment]
    injector = FaultInjector(seed=8, schedule=lambda pair: plan[pair]).attach(station)
    machine = CellStateMachine()
    log = ProductionLog(tmp_path / "soak.sqlite3")
    runtime = CellRuntime(station, load_tree("sports"), machine, log=log, quiet=True, faults=injector,
                          pair_timeout_s=30, auto=False, wait_timeout_s=10.0)
    commands: list[str] = []

    def operator(state: State) -> bool:
        """What a person does at a stopped cell: bring devices back, clear the arm's stop, then the command."""
        injector.revive()
        station.station.arm.reset()
        command = "clear" if state is State.ABORTED else "unsuspend" if state is State.SUSPENDED else "unhold"
        commands.append(command)
        return bool(machine.command(command))

    try:
        summaries = operate(runtime, PAIRS, "random", 8, operator, timeout=HANG_S)
    finally:
        station.close()
    cycles = log.cycles()
    log.close()
    assert machine.state is State.COMPLETE and len(summaries) == PAIRS
    assert len(cycles) == PAIRS and all(c.outcome in ("success", "failure", "aborted", "stopped") for c in cycles)
    stops = [f for f in injector.fired if f.name in ("protective_stop", "estop", "device_killed", "camera_killed")]
    assert stops and len(commands) == len(stops)  # every stop waited for exactly one operator command
    assert injector.motions.after(injector.stops[-1][1]) > 0  # production went on after the last stop
    assert {f.name for f in injector.fired} >= {"slip", "protective_stop", "estop", "device_killed", "camera_killed"}
    held = [s for s in summaries if s["interruptions"]]
    assert held and all(s["steps"][-1]["skill"] != "hold" for s in held)  # every held pair was resumed to its end
    failed = [c for c in cycles if c.outcome != "success"]
    assert all(c.failure_reason for c in failed)  # every cycle that did not pack says why
    assert sum(c.outcome == "success" for c in cycles) >= PAIRS // 2
