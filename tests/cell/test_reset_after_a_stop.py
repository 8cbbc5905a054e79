"""An operator's reset after an emergency or protective stop: it clears the arm where the arm allows it,
or refuses with the arm's reason and leaves the cell Stopped, never ending the controller."""

from __future__ import annotations

import threading
from functools import partial
from typing import Any

import pytest

from cell.cli import main
from cell.faults import FaultInjector, FaultRequest
from cell.runtime.control import CellControlError, read_state, send_command
from cell.runtime.controller import CellRuntime
from cell.runtime.packml import CellStateMachine, State
from cell.station import DirectStation
from hal.interfaces import CommandRefusedError
from hal.messages import ArmMode
from hal.transport.config import free_loopback_endpoint, loopback_config, open_session
from hal.transport.keys import KeySpace
from tests.waiting import wait_until
from trees.loader import load_tree

pytestmark = pytest.mark.slow

WAIT_S = 30.0


def _wait(predicate: Any, what: str, timeout: float = WAIT_S) -> None:
    wait_until(predicate, what, timeout=timeout, poll_s=0.005)


def test_the_operators_reset_after_an_emergency_stop_over_zenoh_clears_the_arm_and_the_cell_runs_again(
        capsys: pytest.CaptureFixture[str]) -> None:
    # The case: the embedded zenoh station, `--fault estop` in every pair; clear, reset, start.
    endpoint = free_loopback_endpoint()
    result: list[int] = []
    argv = ["run", "--control", endpoint, "--fault", "estop", "--perception", "oracle", "--combo", "side+side-io",
            "--seed", "1", "--pairs", "2", "--wait-s", "3"]
    controller = threading.Thread(target=lambda: result.append(main(argv)), daemon=True)
    controller.start()
    keys = KeySpace()
    session = open_session(loopback_config(connect=[endpoint]))

    def state_is(name: str) -> bool:
        try:
            return bool(read_state(session, keys, timeout=0.5)["state"] == name)
        except CellControlError:
            return False  # the controller is still opening its station

    try:
        _wait(lambda: state_is("Stopped"), "Stopped at start")
        for command, reached in (("reset", "Idle"), ("start", "Aborted"), ("clear", "Stopped"), ("reset", "Idle"),
                                 ("start", "Aborted")):  # the second pair is e-stopped too: the fault is in every pair
            assert send_command(session, keys, command)["ok"], command
            _wait(partial(state_is, reached), f"{reached} after {command}")
            assert controller.is_alive(), f"the controller exited after {command}"
        assert read_state(session, keys)["last_fault"]["reason"].count("emergency_stop")
    finally:
        session.close()
        controller.join(timeout=30.0)
    assert not controller.is_alive() and result == [1]  # ended by --wait-s in Aborted
    assert "could not send the arm home" not in capsys.readouterr().err


class _LatchedEmergencyStop:
    """The arm's reset refuses while its emergency-stop button is still pressed (as a UR5e's does)."""

    def __init__(self, arm: Any) -> None:
        self.arm, self.pressed, self.resets = arm, True, 0
        self._reset = arm.reset
        arm.reset = self

    def __call__(self) -> None:
        self.resets += 1
        if self.pressed:
            raise CommandRefusedError("the emergency-stop button is still pressed: release it, then reset")
        self._reset()


def test_a_reset_the_arm_refuses_leaves_the_cell_stopped_with_the_reason_and_a_later_reset_succeeds() -> None:
    station = DirectStation.create("sports", "sports", seed=1)
    arm = station.station.arm
    button = _LatchedEmergencyStop(arm)
    injector = FaultInjector(seed=1, schedule=lambda pair: [FaultRequest("estop")] if pair == 0 else []).attach(station)
    machine = CellStateMachine()
    runtime = CellRuntime(station, load_tree("sports"), machine, quiet=True, faults=injector, auto=False,
                          wait_timeout_s=20.0)
    summaries: list[list[dict[str, Any]]] = []

    def machine_in(state: State) -> bool:
        return machine.state is state

    worker = threading.Thread(target=lambda: summaries.append(runtime.run(2, "side+side-io", 1)), daemon=True)
    worker.start()
    try:
        for command, reached in (("reset", State.IDLE), ("start", State.ABORTED), ("clear", State.STOPPED)):
            assert machine.command(command).ok
            _wait(partial(machine_in, reached), reached.value)
        assert machine.command("reset").ok
        _wait(lambda: button.resets == 1 and machine.state is State.STOPPED, "the refused reset")
        fault = machine.last_fault
        assert fault is not None and "emergency-stop button is still pressed" in fault.reason
        assert arm.mode is ArmMode.EMERGENCY_STOP and worker.is_alive()
        button.pressed = False  # a person released the button
        assert machine.command("reset").ok
        _wait(lambda: machine.state is State.IDLE, "Idle after the second reset")
        assert arm.mode is ArmMode.IDLE
        assert machine.command("start").ok
        worker.join(timeout=60.0)
    finally:
        if worker.is_alive():
            machine.command("abort")
            worker.join(timeout=30.0)
        station.close()
    assert not worker.is_alive() and machine.state is State.COMPLETE
    assert summaries[0][0]["success"] is False and summaries[0][1]["success"] is True


def test_exit_on_stop_ends_the_controller_once_the_cell_is_stopped(capsys: pytest.CaptureFixture[str]) -> None:
    endpoint = free_loopback_endpoint()
    result: list[int] = []
    argv = ["run", "--control", endpoint, "--perception", "oracle", "--combo", "side+side-io", "--seed", "1",
            "--time-scale", "4", "--exit-on-stop", "--wait-s", "30"]
    controller = threading.Thread(target=lambda: result.append(main(argv)), daemon=True)
    controller.start()
    keys = KeySpace()
    session = open_session(loopback_config(connect=[endpoint]))

    def state() -> str | None:
        try:
            return str(read_state(session, keys, timeout=0.5)["state"])
        except CellControlError:
            return None

    try:
        _wait(lambda: state() == "Stopped", "Stopped at start")
        assert send_command(session, keys, "reset")["ok"]
        _wait(lambda: state() == "Idle", "Idle")
        assert controller.is_alive()  # the Stopped it started in does not end it: only an operator's stop
        assert send_command(session, keys, "start")["ok"]
        _wait(lambda: state() == "Execute", "Execute")
        assert send_command(session, keys, "stop")["ok"]
        controller.join(timeout=WAIT_S)
    finally:
        session.close()
        controller.join(timeout=30.0)
    assert not controller.is_alive() and result == [1]
    assert "the cell was stopped (--exit-on-stop)" in capsys.readouterr().err
