"""What the operator must do next, in words, for each PackML state: what the HMI and ``cell command status`` show.

A packaging-line operator reads the state's name and one sentence: what the cell is doing or why it
waits, and which command (button) moves it on. A fault that brought the cell to rest is named first,
so the operator knows what to clear before pressing anything. The cell runs in one PackML unit mode,
Production (no Maintenance or Manual mode: jogging belongs to the robot's own teach pendant).
"""

from __future__ import annotations

from cell.runtime.packml import Fault, Severity, State

UNIT_MODE = "Production"
"""The cell's PackML unit mode (the only one it runs)."""

_WHAT_NEXT: dict[State, str] = {
    State.STOPPED: "Stopped. Press Reset: the arm goes home, then the cell waits in Idle.",
    State.RESETTING: "Resetting: the arm's stop is cleared and the arm goes home. Wait for Idle.",
    State.IDLE: "Idle, ready. Put a pair of shoes and an empty box on the table, then press Start.",
    State.STARTING: "Starting the order. Wait for Execute.",
    State.EXECUTE: "Packing. Hold pauses the pair where it is (the arm halts); Stop ends it.",
    State.COMPLETING: "The order is done; finishing. Wait for Complete.",
    State.COMPLETE: "The order is complete. Take the packed box away, then press Reset for the next order.",
    State.HOLDING: "Holding: the arm is halting. Wait for Held.",
    State.HELD: "Held: nothing moves. Clear the cause, then press Unhold to resume the same pair.",
    State.UNHOLDING: "Resuming the held pair. Wait for Execute.",
    State.SUSPENDING: "Suspending: the arm is halting. Wait for Suspended.",
    State.SUSPENDED: "Suspended by a condition outside the cell. Fix it (camera, box, shoes), then press Unsuspend.",
    State.UNSUSPENDING: "Resuming the suspended pair. Wait for Execute.",
    State.STOPPING: "Stopping: the arm is halting. Wait for Stopped.",
    State.ABORTING: "Aborting: the arm is halting. Wait for Aborted.",
    State.ABORTED: "Aborted. Release the emergency stop and make the cell safe, press Clear, then Reset.",
    State.CLEARING: "Clearing the abort. Wait for Stopped.",
}

_AT_REST = frozenset({State.HELD, State.SUSPENDED, State.STOPPED, State.ABORTED})


def operator_guidance(state: State, last_fault: Fault | None = None) -> str:
    """One or two sentences: why the cell waits (the fault that stopped it, if any) and what to press next."""
    text = _WHAT_NEXT[state]
    if last_fault is None or state not in _AT_REST or last_fault.severity is Severity.WARNING:
        return text
    return f"{_severity_words(last_fault.severity)}: {last_fault.reason}. {text}"


def _severity_words(severity: Severity) -> str:
    return {Severity.EMERGENCY: "Emergency stop", Severity.PROTECTIVE: "Protective stop",
            Severity.EXTERNAL: "Outside the cell"}.get(severity, "Warning")
