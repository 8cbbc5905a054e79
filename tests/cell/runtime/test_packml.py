"""The PackML state machine: every valid transition, every refusal, tree-tick permission, fault paths."""

from __future__ import annotations

import threading

import pytest

from cell.runtime.packml import (
    ACTING_STATES,
    STATE_COMPLETE,
    WAIT_STATES,
    CellStateMachine,
    Command,
    Severity,
    State,
    Transition,
)

S = State
C = Command

# The state model written out by hand from ISA-TR88.00.02 (2015 base model with the optional Hold
# transitions out of the suspend states), independently of cell.runtime.packml.TRANSITIONS.
EXPECTED_COMMANDS: dict[tuple[State, Command], State] = {
    (S.STOPPED, C.RESET): S.RESETTING,
    (S.COMPLETE, C.RESET): S.RESETTING,
    (S.IDLE, C.START): S.STARTING,
    (S.EXECUTE, C.HOLD): S.HOLDING,
    (S.SUSPENDING, C.HOLD): S.HOLDING,
    (S.SUSPENDED, C.HOLD): S.HOLDING,
    (S.UNSUSPENDING, C.HOLD): S.HOLDING,
    (S.HELD, C.UNHOLD): S.UNHOLDING,
    (S.EXECUTE, C.SUSPEND): S.SUSPENDING,
    (S.SUSPENDED, C.UNSUSPEND): S.UNSUSPENDING,
    (S.ABORTED, C.CLEAR): S.CLEARING,
}
for _s in (S.RESETTING, S.IDLE, S.STARTING, S.EXECUTE, S.COMPLETING, S.COMPLETE, S.HOLDING, S.HELD,
           S.UNHOLDING, S.SUSPENDING, S.SUSPENDED, S.UNSUSPENDING):
    EXPECTED_COMMANDS[(_s, C.STOP)] = S.STOPPING
for _s in State:
    if _s not in (S.ABORTING, S.ABORTED):
        EXPECTED_COMMANDS[(_s, C.ABORT)] = S.ABORTING

EXPECTED_SC: dict[State, State] = {
    S.RESETTING: S.IDLE, S.STARTING: S.EXECUTE, S.EXECUTE: S.COMPLETING, S.COMPLETING: S.COMPLETE,
    S.HOLDING: S.HELD, S.UNHOLDING: S.EXECUTE, S.SUSPENDING: S.SUSPENDED, S.UNSUSPENDING: S.EXECUTE,
    S.STOPPING: S.STOPPED, S.ABORTING: S.ABORTED, S.CLEARING: S.STOPPED,
}

ALL_PAIRS = [(s, c) for s in State for c in Command]


def test_seventeen_states_nine_commands() -> None:
    assert len(State) == 17 and len(Command) == 9
    assert set(State) == ACTING_STATES | WAIT_STATES
    assert {S.STOPPED, S.IDLE, S.COMPLETE, S.HELD, S.SUSPENDED, S.ABORTED} == WAIT_STATES
    assert dict(STATE_COMPLETE) == EXPECTED_SC


@pytest.mark.parametrize(("state", "command"), [p for p in ALL_PAIRS if p in EXPECTED_COMMANDS])
def test_valid_command(state: State, command: Command) -> None:
    seen: list[Transition] = []
    m = CellStateMachine(initial=state)
    m.add_observer(seen.append)
    r = m.command(command.value)
    assert r.ok and r.reason == "" and r.state is EXPECTED_COMMANDS[(state, command)]
    assert m.state is EXPECTED_COMMANDS[(state, command)]
    assert [(t.previous, t.state, t.cause) for t in seen] == [(state, r.state, command.value)]


@pytest.mark.parametrize(("state", "command"), [p for p in ALL_PAIRS if p not in EXPECTED_COMMANDS])
def test_refused_command_changes_nothing(state: State, command: Command) -> None:
    seen: list[Transition] = []
    m = CellStateMachine(initial=state)
    m.set_step("pick")
    m.fault("an earlier warning", Severity.WARNING)
    before = m.snapshot()
    m.add_observer(seen.append)
    r = m.command(command)
    assert not r.ok
    assert command.value in r.reason and state.value in r.reason and "valid now" in r.reason
    assert r.state is state and m.snapshot() == before and seen == []


@pytest.mark.parametrize("state", list(State))
def test_state_complete(state: State) -> None:
    m = CellStateMachine(initial=state)
    r = m.state_complete()
    if state in EXPECTED_SC:
        assert r.ok and m.state is EXPECTED_SC[state]
    else:
        assert not r.ok and "wait state" in r.reason and m.state is state


@pytest.mark.parametrize("state", list(State))
def test_tree_ticks_only_in_execute(state: State) -> None:
    assert CellStateMachine(initial=state).may_tick_tree is (state is S.EXECUTE)


def test_unknown_command_and_state_named() -> None:
    m = CellStateMachine()
    r = m.command("launch")
    assert not r.ok and "unknown command 'launch'" in r.reason and "start" in r.reason
    assert m.state is S.STOPPED
    assert "not valid in state Stopped" in m.command("start").reason
    for spelled in ("RESET", "Reset", " reset", "reset\n"):  # a command is its exact name, nothing like it
        r = m.command(spelled)
        assert not r.ok and f"unknown command {spelled!r}" in r.reason and m.state is S.STOPPED
    with pytest.raises(ValueError, match="unknown PackML state 'Running'"):
        CellStateMachine(initial="Running")


def test_full_production_cycle_and_allowed_commands() -> None:
    m = CellStateMachine()
    assert m.allowed_commands() == (C.ABORT, C.RESET)
    for cmd_or_sc, expect in [("reset", S.RESETTING), ("sc", S.IDLE), ("start", S.STARTING), ("sc", S.EXECUTE),
                              ("hold", S.HOLDING), ("sc", S.HELD), ("unhold", S.UNHOLDING), ("sc", S.EXECUTE),
                              ("suspend", S.SUSPENDING), ("sc", S.SUSPENDED), ("unsuspend", S.UNSUSPENDING),
                              ("sc", S.EXECUTE), ("sc", S.COMPLETING), ("sc", S.COMPLETE), ("reset", S.RESETTING)]:
        r = m.state_complete() if cmd_or_sc == "sc" else m.command(cmd_or_sc)
        assert r.ok, r.reason
        assert m.state is expect


def test_emergency_stop_aborts_from_anywhere_and_leaves_only_by_clear_and_reset() -> None:
    for state in State:
        m = CellStateMachine(initial=state)
        r = m.fault("emergency stop pressed", Severity.EMERGENCY, source="arm")
        expected = S.ABORTED if state is S.ABORTED else S.ABORTING
        assert r.ok and m.state is expected
        assert m.last_fault is not None and m.last_fault.reason == "emergency stop pressed"
        assert m.last_fault.state is state and m.last_fault.source == "arm"
    m = CellStateMachine(initial=S.EXECUTE)
    m.fault("emergency stop pressed", "emergency")
    assert not m.may_tick_tree
    m.state_complete()
    assert m.state is S.ABORTED
    for cmd in ("start", "unhold", "reset", "stop", "unsuspend"):
        assert not m.command(cmd).ok and m.state is S.ABORTED
    assert m.command("clear").ok and m.last_fault is None
    m.state_complete()
    assert m.state is S.STOPPED


@pytest.mark.parametrize(("state", "expected"), [
    (S.EXECUTE, S.HOLDING), (S.SUSPENDING, S.HOLDING), (S.SUSPENDED, S.HOLDING), (S.UNSUSPENDING, S.HOLDING),
    (S.STARTING, S.STOPPING), (S.RESETTING, S.STOPPING), (S.COMPLETING, S.STOPPING), (S.UNHOLDING, S.STOPPING),
    (S.HOLDING, S.HOLDING), (S.HELD, S.HELD), (S.IDLE, S.IDLE), (S.STOPPED, S.STOPPED),
    (S.COMPLETE, S.COMPLETE), (S.STOPPING, S.STOPPING), (S.ABORTING, S.ABORTING), (S.ABORTED, S.ABORTED),
    (S.CLEARING, S.CLEARING),
])
def test_protective_stop_or_device_loss(state: State, expected: State) -> None:
    m = CellStateMachine(initial=state)
    r = m.fault("device 'camera' lost its liveliness token", Severity.PROTECTIVE, source="camera")
    assert r.ok and m.state is expected
    assert m.last_fault is not None and m.last_fault.severity is Severity.PROTECTIVE


def test_protective_stop_then_held_waits_for_unhold() -> None:
    m = CellStateMachine(initial=S.EXECUTE)
    m.fault("protective stop", "protective")
    m.state_complete()
    assert m.state is S.HELD and not m.may_tick_tree
    # the device coming back is not a command: nothing happens until unhold
    m.fault("protective stop", "protective")
    assert m.state is S.HELD
    assert not m.command("start").ok
    assert m.command("unhold").ok
    m.state_complete()
    assert m.state is S.EXECUTE and m.may_tick_tree
    assert m.last_fault is not None  # kept for the operator until a reset or clear


@pytest.mark.parametrize(("state", "expected"), [
    (S.EXECUTE, S.SUSPENDING), (S.SUSPENDED, S.SUSPENDED), (S.SUSPENDING, S.SUSPENDING),
    (S.UNSUSPENDING, S.HOLDING), (S.STARTING, S.STOPPING), (S.IDLE, S.IDLE), (S.HELD, S.HELD),
])
def test_external_condition_suspends(state: State, expected: State) -> None:
    m = CellStateMachine(initial=state)
    m.fault("no box at the station", Severity.EXTERNAL)
    assert m.state is expected


def test_warning_is_recorded_only() -> None:
    m = CellStateMachine(initial=S.EXECUTE)
    r = m.fault("camera frame late", "warning")
    assert r.ok and "unchanged" in r.reason and m.state is S.EXECUTE and m.last_fault is not None


def test_bad_fault_arguments() -> None:
    m = CellStateMachine(initial=S.EXECUTE)
    with pytest.raises(ValueError, match="unknown fault severity 'fatal'"):
        m.fault("x", "fatal")
    with pytest.raises(ValueError, match="non-empty"):
        m.fault("  ", Severity.EMERGENCY)
    assert m.state is S.EXECUTE and m.last_fault is None


def test_step_is_kept_and_type_checked() -> None:
    m = CellStateMachine()
    m.current_step = "topple_side"
    assert m.current_step == "topple_side"
    with pytest.raises(TypeError):
        m.set_step(3)  # type: ignore[arg-type]


def test_observer_may_call_back_and_sees_order() -> None:
    m = CellStateMachine(initial=S.EXECUTE)
    seen: list[tuple[State, State]] = []

    def observer(t: Transition) -> None:
        seen.append((t.previous, t.state))
        if t.state is S.HOLDING:
            m.state_complete()  # re-entrant: queued, delivered after this one

    m.add_observer(observer)
    m.command("hold")
    assert seen == [(S.EXECUTE, S.HOLDING), (S.HOLDING, S.HELD)] and m.state is S.HELD
    m.remove_observer(observer)
    m.command("unhold")
    assert len(seen) == 2


def test_thread_safety_no_lost_or_invalid_transitions() -> None:
    """Many threads hammer commands/SC; every observed transition must be a legal one, in a chain."""
    m = CellStateMachine()
    seen: list[Transition] = []
    m.add_observer(seen.append)
    commands = ["reset", "start", "hold", "unhold", "suspend", "unsuspend", "stop", "abort", "clear"]

    def worker(k: int) -> None:
        for i in range(400):
            if (i + k) % 3 == 0:
                m.state_complete()
            else:
                m.command(commands[(i * 7 + k) % len(commands)])

    threads = [threading.Thread(target=worker, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=30)
    assert all(not t.is_alive() for t in threads)
    assert seen, "no transitions happened"
    prev = S.STOPPED
    for t in seen:
        assert t.previous is prev
        if t.cause == "sc":
            assert EXPECTED_SC[t.previous] is t.state
        else:
            assert EXPECTED_COMMANDS[(t.previous, Command(t.cause))] is t.state
        prev = t.state
    assert prev is m.state
