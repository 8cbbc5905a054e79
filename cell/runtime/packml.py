"""The cell's PackML state machine (ISA-TR88.00.02): states, commands, faults, and who may tick the tree.

A packing station runs unattended, so the rules that keep it safe live here, free of any middleware:
the runtime asks :attr:`CellStateMachine.may_tick_tree` before every tick, reports the end of an acting
state with :meth:`CellStateMachine.state_complete` and reports faults with :meth:`CellStateMachine.fault`;
operators send commands with :meth:`CellStateMachine.command`. Nothing here restarts the cell on its
own: every wait state (Idle, Held, Suspended, Complete, Stopped, Aborted) is left only by a command.

Transitions follow the 2015 base state model, including its optional Hold transitions out of
Suspending, Suspended and Unsuspending, so a protective stop or a lost device while the cell is
suspended still ends in Held. A command not valid in the current state is refused with a reason and
changes nothing.

Thread-safe: one lock guards the state; observers are called outside it, one event at a time and in
the order the transitions happened, so an observer may itself query or command the machine.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from enum import StrEnum

_log = logging.getLogger(__name__)


class State(StrEnum):
    """The 17 PackML states; the value is the name shown on ``cell/state`` and in the log."""

    STOPPED = "Stopped"
    RESETTING = "Resetting"
    IDLE = "Idle"
    STARTING = "Starting"
    EXECUTE = "Execute"
    COMPLETING = "Completing"
    COMPLETE = "Complete"
    HOLDING = "Holding"
    HELD = "Held"
    UNHOLDING = "Unholding"
    SUSPENDING = "Suspending"
    SUSPENDED = "Suspended"
    UNSUSPENDING = "Unsuspending"
    STOPPING = "Stopping"
    ABORTING = "Aborting"
    ABORTED = "Aborted"
    CLEARING = "Clearing"


class Command(StrEnum):
    """The nine PackML commands, as sent on ``cell/command``."""

    START = "start"
    STOP = "stop"
    HOLD = "hold"
    UNHOLD = "unhold"
    SUSPEND = "suspend"
    UNSUSPEND = "unsuspend"
    ABORT = "abort"
    CLEAR = "clear"
    RESET = "reset"


class Severity(StrEnum):
    """How bad a fault is, which decides where the cell goes.

    ``emergency``: emergency stop, abort (Aborting, then Aborted). ``protective``: protective stop or a
    device lost; hold (Holding, then Held) where Hold is defined, stop in the other moving states
    (Resetting, Starting, Completing, Unholding). ``external``: a condition outside the cell (no box, no
    shoes fed); suspend from Execute, hold from Unsuspending, stop in the other moving states.
    ``warning``: recorded as the last fault, state unchanged. A cell already at rest stays where it is.
    """

    EMERGENCY = "emergency"
    PROTECTIVE = "protective"
    EXTERNAL = "external"
    WARNING = "warning"


ACTING_STATES: frozenset[State] = frozenset({
    State.RESETTING, State.STARTING, State.EXECUTE, State.COMPLETING, State.HOLDING, State.UNHOLDING,
    State.SUSPENDING, State.UNSUSPENDING, State.STOPPING, State.ABORTING, State.CLEARING})
"""States that end with a state-complete (SC) event from the runtime. Execute is acting: its SC means
the production order is done."""

WAIT_STATES: frozenset[State] = frozenset(State) - ACTING_STATES
"""States left only by a command."""

STATE_COMPLETE: Mapping[State, State] = {
    State.RESETTING: State.IDLE,
    State.STARTING: State.EXECUTE,
    State.EXECUTE: State.COMPLETING,
    State.COMPLETING: State.COMPLETE,
    State.HOLDING: State.HELD,
    State.UNHOLDING: State.EXECUTE,
    State.SUSPENDING: State.SUSPENDED,
    State.UNSUSPENDING: State.EXECUTE,
    State.STOPPING: State.STOPPED,
    State.ABORTING: State.ABORTED,
    State.CLEARING: State.STOPPED,
}
"""Where each acting state goes on its SC event."""

_STOPPABLE = frozenset(State) - {State.STOPPED, State.STOPPING, State.ABORTING, State.ABORTED, State.CLEARING}
_ABORTABLE = frozenset(State) - {State.ABORTING, State.ABORTED}
_HOLDABLE = frozenset({State.EXECUTE, State.SUSPENDING, State.SUSPENDED, State.UNSUSPENDING})
_MOVING_UNHOLDABLE = frozenset({State.RESETTING, State.STARTING, State.COMPLETING, State.UNHOLDING})

TRANSITIONS: Mapping[Command, Mapping[State, State]] = {
    Command.RESET: {State.STOPPED: State.RESETTING, State.COMPLETE: State.RESETTING},
    Command.START: {State.IDLE: State.STARTING},
    Command.HOLD: {s: State.HOLDING for s in _HOLDABLE},
    Command.UNHOLD: {State.HELD: State.UNHOLDING},
    Command.SUSPEND: {State.EXECUTE: State.SUSPENDING},
    Command.UNSUSPEND: {State.SUSPENDED: State.UNSUSPENDING},
    Command.STOP: {s: State.STOPPING for s in _STOPPABLE},
    Command.ABORT: {s: State.ABORTING for s in _ABORTABLE},
    Command.CLEAR: {State.ABORTED: State.CLEARING},
}
"""For each command, the states it is valid in and the state it leads to. Anything else is refused."""


@dataclass(frozen=True)
class Result:
    """What became of a command or event: ``ok`` and, when refused, the reason; the state after it."""

    ok: bool
    reason: str
    state: State

    def __bool__(self) -> bool:
        return self.ok


@dataclass(frozen=True)
class Fault:
    """A fault as reported by the runtime: why, how bad, the state it hit, and when (wall clock, s)."""

    reason: str
    severity: Severity
    state: State
    time: float
    source: str = ""

    def to_json(self) -> dict[str, object]:
        return {"reason": self.reason, "severity": str(self.severity), "state": str(self.state),
                "time": self.time, "source": self.source}


@dataclass(frozen=True)
class Transition:
    """One change of state, handed to observers. ``cause`` is the command name, ``"sc"`` or ``"fault"``;
    ``fault`` the fault that caused it, ``last_fault`` and ``step`` as they were at the change."""

    previous: State
    state: State
    cause: str
    fault: Fault | None = None
    time: float = 0.0
    step: str | None = None
    last_fault: Fault | None = None


Observer = Callable[[Transition], None]


class CellStateMachine:
    """The cell's PackML state, changed only by commands, state-complete events and faults.

    ``initial`` is Stopped by default: a controller that starts (or restarts after a crash) waits for an
    operator's reset and start, and never resumes production on its own.
    """

    def __init__(self, initial: State | str = State.STOPPED, clock: Callable[[], float] = time.time) -> None:
        self._state = _parse_state(initial)
        self._clock = clock
        self._lock = threading.RLock()
        self._notify_lock = threading.Lock()
        self._draining = _DrainFlag()
        self._pending: deque[Transition] = deque()
        self._observers: list[Observer] = []
        self._step: str | None = None
        self._last_fault: Fault | None = None

    # ---------------------------------------------------------------------------------- queries

    @property
    def state(self) -> State:
        with self._lock:
            return self._state

    @property
    def may_tick_tree(self) -> bool:
        """True only in Execute: the packing tree may be ticked (and so may send motion)."""
        with self._lock:
            return self._state is State.EXECUTE

    @property
    def current_step(self) -> str | None:
        """The step the runtime last reported (e.g. the running skill), or None."""
        with self._lock:
            return self._step

    @current_step.setter
    def current_step(self, step: str | None) -> None:
        self.set_step(step)

    @property
    def last_fault(self) -> Fault | None:
        """The most recent fault, kept until a reset or clear succeeds."""
        with self._lock:
            return self._last_fault

    def allowed_commands(self) -> tuple[Command, ...]:
        """The commands valid in the current state, in declaration order."""
        with self._lock:
            return tuple(c for c in Command if self._state in TRANSITIONS[c])

    def snapshot(self) -> tuple[State, str | None, Fault | None]:
        """State, step and last fault read together (one lock), for publishing."""
        with self._lock:
            return self._state, self._step, self._last_fault

    # --------------------------------------------------------------------------------- changes

    def set_step(self, step: str | None) -> None:
        """Record the current step; observers are not called (a step is not a state change)."""
        if step is not None and not isinstance(step, str):
            raise TypeError(f"step must be a string or None, got {type(step).__name__}")
        with self._lock:
            self._step = step

    def command(self, name: Command | str) -> Result:
        """Apply an operator command; a command not valid now is refused with a reason, nothing changes."""
        try:
            cmd = Command(name)  # exactly a command's name: "RESET" or " reset" is not one
        except ValueError:
            valid = ", ".join(c.value for c in Command)
            return Result(False, f"unknown command {name!r}; valid commands: {valid}", self.state)
        with self._lock:
            target = TRANSITIONS[cmd].get(self._state)
            if target is None:
                allowed = ", ".join(c.value for c in Command if self._state in TRANSITIONS[c]) or "none"
                result = Result(False, f"command {cmd.value!r} is not valid in state {self._state.value}; "
                                       f"valid now: {allowed}", self._state)
            else:
                if cmd in (Command.RESET, Command.CLEAR):
                    self._last_fault = None
                self._move(target, cmd.value, None)
                result = Result(True, "", target)
        self._drain()
        return result

    def state_complete(self) -> Result:
        """The runtime finished the current acting state (SC); refused in a wait state."""
        with self._lock:
            target = STATE_COMPLETE.get(self._state)
            if target is None:
                result = Result(False, f"state {self._state.value} is a wait state; it ends only by a command",
                                self._state)
            else:
                self._move(target, "sc", None)
                result = Result(True, "", target)
        self._drain()
        return result

    def fault(self, reason: str, severity: Severity | str, source: str = "") -> Result:
        """Report a fault; the cell goes where the severity says (see :class:`Severity`).

        A fault is never refused: it is always recorded as the last fault and ``ok`` is True; ``reason``
        says whether it moved the cell or found it already at rest (for instance a protective stop while
        Held). Raises ValueError for an empty reason or an unknown severity.
        """
        if not isinstance(reason, str) or not reason.strip():
            raise ValueError("fault reason must be a non-empty text that says what happened")
        try:
            sev = Severity(severity)
        except ValueError as exc:
            valid = ", ".join(s.value for s in Severity)
            raise ValueError(f"unknown fault severity {severity!r}; valid: {valid}") from exc
        with self._lock:
            record = Fault(reason, sev, self._state, self._clock(), source)
            self._last_fault = record
            target = self._fault_target(sev)
            if target is None:
                result = Result(True, f"fault recorded; state {self._state.value} unchanged", self._state)
            else:
                self._move(target, "fault", record)
                result = Result(True, f"fault moved the cell to {target.value}", target)
        self._drain()
        return result

    def add_observer(self, observer: Observer) -> None:
        """Call ``observer(transition)`` after every state change (outside the state lock)."""
        with self._lock:
            self._observers.append(observer)

    def remove_observer(self, observer: Observer) -> None:
        with self._lock:
            self._observers.remove(observer)

    # ------------------------------------------------------------------------------- internals

    def _fault_target(self, severity: Severity) -> State | None:
        s = self._state
        if severity is Severity.EMERGENCY:
            return State.ABORTING if s in _ABORTABLE else None
        if severity is Severity.WARNING:
            return None
        if severity is Severity.EXTERNAL:
            if s is State.EXECUTE:
                return State.SUSPENDING
            if s is State.UNSUSPENDING:
                return State.HOLDING  # Suspend is not defined here; Hold is (2015 extension)
        elif s in _HOLDABLE:
            return State.HOLDING  # protective: Held waits for an explicit unhold
        if s in _MOVING_UNHOLDABLE:
            return State.STOPPING  # the cell may be moving but neither Hold nor Suspend is defined: stop
        return None  # at rest already (Idle, Held, Stopped, Complete, ...) or already stopping/aborting

    def _move(self, target: State, cause: str, fault: Fault | None) -> None:
        previous = self._state
        self._state = target
        self._pending.append(Transition(previous, target, cause, fault, self._clock(), self._step,
                                        self._last_fault))

    def _drain(self) -> None:
        if self._draining.active:
            return  # an observer changed the state: the loop below this call delivers that event next
        with self._notify_lock:
            self._draining.active = True
            try:
                self._drain_locked()
            finally:
                self._draining.active = False

    def _drain_locked(self) -> None:
        while True:
            with self._lock:
                if not self._pending:
                    return
                event = self._pending.popleft()
                observers = list(self._observers)
            for observer in observers:
                try:
                    observer(event)
                except Exception:  # one broken observer must not stop the others or the machine
                    _log.exception("observer %r failed on %s -> %s", observer, event.previous, event.state)


class _DrainFlag(threading.local):
    """Per thread: is this thread delivering events to observers right now (re-entrancy guard)."""

    active: bool = False


def _parse_state(value: State | str) -> State:
    if isinstance(value, State):
        return value
    for s in State:
        if value.strip().lower() == s.value.lower():
            return s
    raise ValueError(f"unknown PackML state {value!r}; valid: {', '.join(s.value for s in State)}")
