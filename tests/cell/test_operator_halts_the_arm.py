"""An operator's hold, suspend, stop and abort halt the arm, across processes, and nothing moves after.

Three processes, as on a station: the simulated devices (`cell devices --sim`, real time x2), the
controller (`cell run --config ... --control ...`) and this test, which records every `arm/state`
sample and sends the commands. Each case waits for the k-th motion of the pair (several points of it:
the first segment of the first skill, a later segment, the second skill), sends the command, and
checks that the arm's own state shows it halted (joint speed 0, not moving) soon after, that the cell
reaches its rest state only once the arm is halted, that no sample moves until the operator's next
command, and that the interrupted step is in the production log with the robot time it took.

No latency is asserted: HALT_GUARD_S is a hang guard, and the latency (a few ms) is measured by
`scripts/bench_operator_stop.py`, printed, not asserted, so a loaded machine does not fail the suite.
What catches an arm that runs on (the bug this pins: 0.9-3 s of motion through further segments) is
the quiet window: from the first halted sample on, no sample may move until the next command.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pytest
import zenoh

from cell.runtime.control import CellControlError, read_state, send_command
from cell.runtime.production_log import ProductionLog
from hal.transport.config import free_loopback_endpoint, loopback_config, open_session
from hal.transport.keys import KeySpace
from tests.arm_motion import STILL, ArmRecorder, ArmSample, stop_controller
from tests.devices import sim_station_config

if TYPE_CHECKING:
    from tests.devices import DeviceFactory, DeviceProcess

pytestmark = pytest.mark.slow

KEYS = KeySpace("halt1")
HALT_GUARD_S = 5.0
"""Hang guard: command -> a received arm/state sample that shows the arm halted (measured: under 15 ms)."""
QUIET_S = 1.0
"""How long after the rest state the arm must stay exactly where it halted."""
WAIT_S = 60.0
"""Hang guard for the cell to reach a state or the arm to start a motion (a pair takes ~8 s here)."""


@dataclass
class Cell:
    devices: DeviceProcess
    controller: subprocess.Popen[str]
    session: zenoh.Session
    arm: ArmRecorder
    log_path: Path
    started: float = 0.0

    def state(self) -> dict[str, Any]:
        return read_state(self.session, KEYS, timeout=2.0)

    def wait_state(self, name: str, timeout: float = WAIT_S) -> dict[str, Any]:
        deadline, last = time.monotonic() + timeout, {}
        while time.monotonic() < deadline:
            assert self.controller.poll() is None, f"the controller exited ({self.controller.returncode})"
            try:
                last = self.state()
            except CellControlError:
                continue  # the controller is still opening its station
            if last["state"] == name:
                return last
            time.sleep(0.005)
        raise AssertionError(f"cell not {name} within {timeout} s; last: {last}")

    def command(self, name: str) -> float:
        """Send ``name``; returns when it was sent (monotonic). The controller must accept it."""
        sent = time.monotonic()
        reply = send_command(self.session, KEYS, name, timeout=5.0)
        assert reply["ok"], reply
        return sent

    def start_packing(self) -> None:
        self.wait_state("Stopped")
        self.command("reset")
        self.wait_state("Idle")
        self.started = self.command("start")

    def wait_for_motion(self, k: int) -> None:
        """Until the arm is moving in the ``k``-th motion since start (and 0.1 s into it)."""
        self.arm.wait_until(lambda: self.arm.motions_started(self.started) >= k, f"motion {k} of the pair")
        time.sleep(0.1)


@pytest.fixture
def cell(tmp_path: Path, device_process: DeviceFactory, repo_root: Path) -> Iterator[Cell]:
    device_endpoint, control_endpoint = free_loopback_endpoint(), free_loopback_endpoint()
    devices = device_process(device_endpoint, "--cell-id", KEYS.cell_id, "--time-scale", "2", "--seed", "1")
    config = sim_station_config(tmp_path / "station.toml", KEYS.cell_id, device_endpoint, perception="oracle")
    log_path = tmp_path / "production.sqlite3"
    controller = subprocess.Popen(
        [sys.executable, "-m", "cell", "run", "--config", str(config), "--control", control_endpoint,
         "--combo", "top+side", "--seed", "1", "--pairs", "1", "--wait-s", "120", "--log", str(log_path)],
        cwd=repo_root, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    session = open_session(loopback_config(connect=[device_endpoint, control_endpoint]))
    recorder = ArmRecorder()
    subscriber = session.declare_subscriber(KEYS.arm_state, recorder)
    try:
        yield Cell(devices, controller, session, recorder, log_path)
    finally:
        subscriber.undeclare()
        session.close()
        stop_controller(controller)
        assert devices.stop() == 0


def assert_halted_and_still(cell: Cell, sent: float, rest_state: str) -> ArmSample:
    """The arm halted within the guard after ``sent``, the cell rests, and the arm stays put for QUIET_S."""
    cell.arm.wait_until(lambda: any(s.speed <= STILL and s.mode != "moving" for s in cell.arm.since(sent)),
                        "the arm halting after the command", timeout=HALT_GUARD_S)
    halted = next(s for s in cell.arm.since(sent) if s.speed <= STILL and s.mode != "moving")
    cell.wait_state(rest_state)
    rested = time.monotonic()
    cell.arm.wait_until(lambda: bool(cell.arm.since(rested + QUIET_S)), "arm/state streaming through the quiet window")
    after = cell.arm.since(halted.received)
    moved = [s for s in after if s.speed > STILL or s.mode == "moving" or s.q != halted.q]
    assert not moved, f"the arm moved after it halted: {moved[0]}"
    return halted


def _interrupted_step(log_path: Path) -> tuple[str, str, float]:
    with ProductionLog(log_path, create=False) as log:
        (cycle,) = log.cycles()
        steps = log.steps(cycle.id)
    canceled = [s for s in steps if s.result == "canceled"]
    assert canceled, f"no canceled step logged: {[(s.skill, s.result) for s in steps]}"
    return canceled[0].skill, canceled[0].message, canceled[0].duration_s


@pytest.mark.parametrize(("command", "rest", "nth_motion", "then", "after"), [
    ("hold", "Held", 1, "unhold", "Execute"),
    ("suspend", "Suspended", 3, "unsuspend", "Execute"),
    ("stop", "Stopped", 2, "reset", "Idle"),
    ("abort", "Aborted", 6, "clear", "Stopped"),
])
def test_an_operator_command_halts_the_arm_at_once_and_nothing_moves_until_the_next_command(
        cell: Cell, command: str, rest: str, nth_motion: int, then: str, after: str) -> None:
    cell.start_packing()
    cell.wait_for_motion(nth_motion)
    sent = cell.command(command)
    assert_halted_and_still(cell, sent, rest)
    resumed = cell.command(then)
    cell.wait_state(after)
    if then in ("unhold", "unsuspend"):  # the same pair goes on: perceive, re-plan, move again
        cell.arm.wait_until(lambda: cell.arm.motions_started(resumed) >= 1, "a motion after " + then)
    cell.command("abort")
    cell.wait_state("Aborted")
    assert stop_controller(cell.controller) == 1  # SIGTERM in Aborted: the run ends, not every pair packed
    skill, message, robot_time_s = _interrupted_step(cell.log_path)
    assert "canceled during step" in message and robot_time_s > 0, (skill, message, robot_time_s)


def test_a_signal_stops_the_arm_and_the_controller_exits_at_rest(cell: Cell) -> None:
    cell.start_packing()
    cell.wait_for_motion(2)
    sent = time.monotonic()
    cell.controller.send_signal(signal.SIGTERM)
    cell.arm.wait_until(lambda: any(s.speed <= STILL and s.mode != "moving" for s in cell.arm.since(sent)),
                        "the arm halting after SIGTERM", timeout=HALT_GUARD_S)
    halted = next(s for s in cell.arm.since(sent) if s.speed <= STILL and s.mode != "moving")
    assert cell.controller.wait(timeout=30) == 1
    assert cell.controller.stdout is not None
    output = cell.controller.stdout.read()
    assert "stopped by SIGTERM: the cell is Stopped" in output, output[-2000:]
    ended = time.monotonic()
    cell.arm.wait_until(lambda: bool(cell.arm.since(ended + QUIET_S)), "arm/state streaming after the exit")
    assert all(s.speed <= STILL and s.q == halted.q for s in cell.arm.since(halted.received))
