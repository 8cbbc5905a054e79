"""The cell runtime: pairs packed under the PackML state machine, each pair one cycle of the production log.

:class:`CellRuntime` owns a :class:`cell.runtime.packml.CellStateMachine` and runs the acting states:
Resetting (the arm's stop cleared where it allows that, arm home; a refusal stops the cell with the
reason) -> Idle, Starting -> Execute, Execute = pairs one after another with the tree ticked only
while ``may_tick_tree``. A hold, suspend, stop or abort (operator command, fault or signal) interrupts
the pair within one tick (the running skill is cancelled and the arm stopped) and the acting state is
completed (Holding -> Held, ...) only once the arm reports it has halted. A guard halt of the tree is reported as a fault:
an emergency stop aborts; a protective stop, the arm's watchdog or a lost arm or gripper hold; a lost
camera while no skill was running suspends (an external condition: nothing was moving).

A held or suspended pair is **the same pair** after unhold/unsuspend: the world is not reset, the
shoes stay where they are, the tree perceives and re-plans from them, and the production log keeps
one cycle for it with the interruption noted as steps (``hold``/``suspend`` then ``resume``). Before
every attempt the devices are checked: an arm still in a protective stop or a device still missing
after an unhold puts the cell straight back into Held (or Suspended), without a motion. When the
pairs are done: Completing -> Complete.

``auto=True`` (a person's ``cell run``) issues reset and start itself and ends the run in any wait
state nobody can leave (Held, Suspended, Stopped, Aborted); a pair left unfinished there is logged
as stopped. ``auto=False`` (``cell run --control``) waits for an operator's commands on
``cell/command``, as an unattended station must.
"""

from __future__ import annotations

import threading
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import IO, Any, Protocol

import py_trees

from behaviours.world_model import StepRecord
from cell.runtime.contracts import Station
from cell.runtime.observers import PairObserver
from cell.runtime.packml import WAIT_STATES, CellStateMachine, Command, Severity, State, Transition
from cell.runtime.pairs import (
    PAIR_TIMEOUT_S,
    PairHooks,
    pack_pair,
    pick_combo,
    simulated_box,
    simulated_shoe,
)
from cell.runtime.production_log import Outcome, ProductionLog
from hal.interfaces import CommandRefusedError, DeviceError
from hal.messages import NEEDS_RESET, ArmMode, GripperCommand
from skills.results import MotionInterrupted, SkillStatus
from trees.loader import TreeSpec, load_tree

INTERRUPTING = {State.HOLDING: "hold", State.SUSPENDING: "suspend", State.STOPPING: "stop",
                State.ABORTING: "abort"}
"""Acting states that end a running pair attempt, and the word the summary gives for it."""
RESUMABLE = frozenset({State.HOLDING, State.SUSPENDING})
"""Where an interrupted pair waits to be resumed (the same pair, after unhold/unsuspend)."""
EXTERNAL_DEVICES = frozenset({"camera"})
"""Devices whose loss, while nothing moves, is an external condition (suspend) rather than a stop (hold)."""

ARM_HALT_WAIT_S = 2.0
"""How long an interrupting state (Holding, Suspending, Stopping, Aborting) waits for the arm to report it
has halted before it escalates to an emergency stop. The stop itself is sent within one tick of the
command (a few ms); the arm halts at its next control cycle (2 ms) and streams that at 500 Hz."""
HALTED_QD = 1e-6
"""The largest joint speed (rad/s) in a state sample that counts as halted."""
POLL_S = 0.02
"""The longest a wait state goes without looking at the machine (it wakes at once on a state change)."""
FRESH_STATE_WAIT_S = 1.0
"""How long the device check waits for an arm state sampled after it began (a stream at 500 Hz: ms)."""
STOP_DETAIL_WAIT_S = 1.0
"""How long the runtime waits for the arm's answer to the motion a stop cut short (to name the cause)."""


class PairFaults(Protocol):
    """Fault injection as the runtime tells it of each pair (cell.faults.FaultInjector)."""

    def begin_pair(self, index: int, resume: bool = False) -> None: ...


@dataclass
class _Cycle:
    """One pair across its attempts: a hold or suspend interrupts an attempt, unhold/unsuspend resumes it."""

    index: int
    seed: int
    combo: str
    cycle_id: int | None
    attempts: list[dict[str, Any]] = field(default_factory=list)
    interruptions: list[dict[str, Any]] = field(default_factory=list)
    steps: list[dict[str, Any]] = field(default_factory=list)
    interrupted_at: float | None = None
    started: bool = False
    """The world was reset for it and its tree ran (a hold during the home move before it leaves it unstarted)."""


class CellRuntime:
    """Runs ``pairs`` pairs on ``station`` with tree ``spec`` under ``machine`` (see module docstring)."""

    def __init__(self, station: Station, spec: TreeSpec, machine: CellStateMachine | None = None, *,
                 log: ProductionLog | None = None, auto: bool = True, recorder: PairObserver | None = None,
                 quiet: bool = False, out: IO[str] | None = None, pair_timeout_s: float = PAIR_TIMEOUT_S,
                 on_summary: Callable[[dict[str, Any]], None] | None = None,
                 wait_timeout_s: float | None = None, faults: PairFaults | None = None, exit_on_stop: bool = False,
                 tree_loader: Callable[[str], TreeSpec] = load_tree, orders: int | None = 1) -> None:
        self.station = station
        self.faults = faults  # a cell.faults.FaultInjector attached to the station, told of each pair
        self.spec = spec
        self.machine = machine or CellStateMachine()
        self.log = log
        self.auto = auto
        self.recorder = recorder
        self.quiet = quiet
        self.out = out
        self.pair_timeout_s = pair_timeout_s
        self.on_summary = on_summary
        self.wait_timeout_s = wait_timeout_s
        self.exit_on_stop = exit_on_stop
        self.tree_loader = tree_loader
        self.orders = orders
        """Orders to run before returning at Complete; None: every order an operator starts (a line machine)."""
        self._orders_done = 0
        self._next_spec: TreeSpec | None = None
        self.run_id = uuid.uuid4().hex[:12]
        self.summaries: list[dict[str, Any]] = []
        self.end_reason: str | None = None
        self._pending: _Cycle | None = None
        self._done = 0
        """Pairs ended in this run, over all orders (pair i of the run uses seed + i)."""
        self._order_done = 0
        """Pairs ended in the current order: one that a stop or abort interrupted goes on at the next start."""
        self._stopped_by_operator = False
        self._exit_reason: str | None = None
        self._changed = threading.Event()

    # ------------------------------------------------------------------------------ the loop

    def run(self, pairs: int, combo: str, seed: int) -> list[dict[str, Any]]:
        """Pack orders of ``pairs`` pairs (pair i of the run: seed + i); returns the summaries of the pairs that ended.

        ``auto`` runs one order and returns at Complete, and so does a run for ``orders`` orders once
        they are done. With ``orders`` None the cell is a machine on a line: from Complete the
        operator's reset and start begin the next order, and the run ends only on a signal
        (:meth:`request_exit`), ``wait_timeout_s`` without a command or ``exit_on_stop``.
        """
        changed = self._changed  # a wait state ends on the operator's command, not on a poll period

        def on_change(transition: Transition) -> None:
            if transition.state is State.STOPPING and transition.cause == Command.STOP.value:
                self._stopped_by_operator = True
            changed.set()
            if self.recorder is not None:
                self.recorder.packml(transition)

        self.machine.add_observer(on_change)
        try:
            return self._run(pairs, combo, seed, changed)
        finally:
            self.machine.remove_observer(on_change)

    def select_tree(self, name: str) -> str:
        """Changeover: the next order runs tree ``name`` (a name of trees/data or a file); in Idle only.

        The tree is loaded and validated now and takes over at the next Start (the safe boundary: no
        pair runs). Raises ValueError with why it is refused (the tree file's problems with file:line,
        a shoe type the simulated station does not hold, a cell not in Idle); the current tree stays.
        Thread-safe (the control server's worker calls it).
        """
        state = self.machine.state
        if state is not State.IDLE:
            raise ValueError(f"the next order's tree is chosen in Idle; the cell is {state.value}")
        spec = self.tree_loader(name)
        held = simulated_shoe(self.station)
        if held is not None and spec.shoe_type != held:
            raise ValueError(f"tree {name!r} is for {spec.shoe_type!r} shoes but the simulated station holds "
                             f"{held!r} shoes")
        self._next_spec = spec
        return f"the next order runs {spec.path} ({spec.shoe_type} shoes)"

    def request_exit(self, reason: str) -> None:
        """End the run (a signal): the cell is stopped as by an operator's stop and the run returns at rest.

        Thread-safe; call it from any thread but a signal handler's (it takes the machine's lock).
        """
        self._exit_reason = reason
        if Command.STOP in self.machine.allowed_commands():
            self.machine.command(Command.STOP)
        self._changed.set()

    def _run(self, pairs: int, combo: str, seed: int, changed: threading.Event) -> list[dict[str, Any]]:
        if self.log is not None:
            self.log.mark_interrupted()
        if self.auto:
            self._command(Command.RESET)
        waited_since = time.monotonic()
        while True:
            state = self.machine.state
            if self._exit_reason is not None and state in WAIT_STATES:
                self.end_reason = f"{self._exit_reason}: the cell is {state.value}"
                self._abandon_pending()
                return self.summaries
            if state is State.RESETTING:
                self._reset()
            elif state in INTERRUPTING:
                self._come_to_rest(state)
            elif state in (State.UNHOLDING, State.UNSUSPENDING, State.CLEARING):
                self.machine.state_complete()  # nothing moves in these: the arm was halted before
            elif state is State.STARTING:  # the order goes on (after a stop) or a new one begins
                if self._next_spec is not None:  # with the tree chosen for it in Idle
                    self.spec, self._next_spec = self._next_spec, None
                self.machine.state_complete()
            elif state is State.EXECUTE:
                if self._pending is None and self._order_done >= pairs:
                    self.machine.state_complete()  # Execute -> Completing: the order is done
                    continue
                problem = self._device_problem()
                if problem is not None:  # unheld with the arm still stopped or a device still gone
                    self.machine.fault(problem[0], problem[1], source="device check")
                    continue
                self._attempt(combo, seed)
            elif state is State.COMPLETING:
                self._orders_done += 1
                self._order_done = 0  # the next start begins a new order of ``pairs`` pairs
                self.machine.state_complete()
            elif state is State.COMPLETE and (self.auto or (self.orders is not None
                                                             and self._orders_done >= self.orders)):
                return self.summaries  # a person's run, or the orders asked for, are done
            elif state is State.IDLE and self.auto:
                self._command(Command.START)
            elif state is State.STOPPED and self.exit_on_stop and self._stopped_by_operator:
                self.end_reason = "the cell was stopped (--exit-on-stop)"
                return self.summaries
            elif self.auto:
                self.end_reason = f"the cell is {state.value}" + (
                    f": {self.machine.last_fault.reason}" if self.machine.last_fault else "")
                self._abandon_pending()
                return self.summaries
            else:  # a wait state: an operator decides (cell command ...)
                if self.wait_timeout_s is not None and time.monotonic() - waited_since > self.wait_timeout_s:
                    self.end_reason = f"no operator command within {self.wait_timeout_s} s in state {state.value}"
                    self._abandon_pending()
                    return self.summaries
                changed.wait(POLL_S)
                changed.clear()
                continue
            waited_since = time.monotonic()

    def _reset(self) -> None:
        """Resetting: clear the arm's stop where it allows that, send it home, then Idle.

        Anything that prevents it (the arm refuses the reset, a device is missing, the home move
        fails) is a fault with the reason: the cell stops (Stopping, then Stopped), where the operator
        sees why and may reset again; the controller never exits on it. A stop or abort during the
        home move halts the arm and the loop goes on in Stopping or Aborting.
        """
        problem = self._reset_arm()
        if problem is None:
            try:
                self.station.skills.home(interrupted=self._leaving(State.RESETTING))
            except MotionInterrupted:
                return
            except (RuntimeError, DeviceError) as exc:
                problem = f"reset failed: {exc}"
        if problem is not None:
            self.machine.fault(problem, Severity.PROTECTIVE, source="reset")
            return
        self.machine.state_complete()

    def _reset_arm(self) -> str | None:
        """Clear a protective or emergency stop or a fault of the arm; the reason if it cannot be."""
        arm = self.station.arm
        try:
            self._await_fresh_arm_state()
            mode = arm.read_state().mode
            if mode not in NEEDS_RESET:
                return None
            arm.reset()
        except (DeviceError, CommandRefusedError) as exc:
            return f"reset refused: the arm cannot be reset: {exc}"
        return None

    def _leaving(self, state: State) -> Callable[[], str | None]:
        """A gate for a motion run in ``state``: the state the cell left it for, once it has."""
        def gate() -> str | None:
            now = self.machine.state
            return None if now is state else INTERRUPTING.get(now, now.value)
        return gate

    def _come_to_rest(self, state: State) -> None:
        """An interrupting state ends only when the arm has halted; an arm that does not is an emergency."""
        if state in (State.STOPPING, State.ABORTING) and self._pending is not None:
            # a held pair that will not be resumed: it ends here
            self._finish(self._pending, f"{INTERRUPTING[state]} while {self._pending_state()}")
        moving = self._halt_arm()
        if moving is not None:
            self.machine.fault(f"the arm did not halt within {ARM_HALT_WAIT_S} s of {INTERRUPTING[state]}: "
                               f"{moving}", Severity.EMERGENCY, source="halt check")
            if self.machine.state is not state:
                return  # escalated (Holding -> Aborting): the loop completes that state instead
        self.machine.state_complete()

    def _halt_arm(self) -> str | None:
        """Stop the arm and wait (ARM_HALT_WAIT_S) for a state sampled after the stop that shows it halted.

        The pair loop stopped the skill it ran already; this also covers a motion nobody in this
        process started. Returns None once halted, else what the arm last reported. A missing arm
        reports nothing and cannot move on our command: None (the fault that took it says so).
        """
        arm = self.station.arm
        deadline = time.monotonic() + ARM_HALT_WAIT_S
        last = "no state"
        while True:
            try:
                arm.stop()
                state = arm.read_state_since(time.time(), 0.5)
            except DeviceError as exc:
                if not self.station.health.missing_devices():
                    last = f"arm state unavailable: {exc}"
                else:
                    return None
            else:
                speed = float(max(abs(v) for v in state.qd)) if state.qd else 0.0
                if state.mode is not ArmMode.MOVING and speed <= HALTED_QD:
                    return None
                last = f"mode {state.mode.value}, joint speed {speed:.4f} rad/s"
            if time.monotonic() > deadline:
                return last
            time.sleep(0.01)

    def _command(self, command: Command) -> None:
        result = self.machine.command(command)
        if not result.ok:
            raise RuntimeError(f"PackML: {result.reason}")

    def _pending_state(self) -> str:
        return "held" if self._pending is not None and self._pending.interruptions \
            and self._pending.interruptions[-1]["state"] == State.HELD.value else "suspended"

    # ------------------------------------------------------------------------------ one attempt

    def _attempt(self, combo: str, seed: int) -> None:
        """Run the pending pair (resumed) or the next one; decide whether it ended or waits to resume."""
        cycle, resume = self._pending, self._pending is not None and self._pending.started
        if cycle is None:
            cycle = self._new_cycle(combo, seed + self._done)
        elif resume:
            self._note_resume(cycle)
        if self.faults is not None:
            self.faults.begin_pair(cycle.index, resume)
        hooks = PairHooks(gate=self._gate, tick=self._tick, step=lambda record: self._step_ended(cycle, record),
                          planned=self.recorder.plan if self.recorder is not None else None)
        label = f"pair {cycle.index + 1}" + (" (resumed)" if resume else "")
        try:
            if resume:
                self._release_held_shoe()
            summary = pack_pair(self.station, self.spec, cycle.combo, cycle.seed, quiet=self.quiet,
                                recorder=self.recorder, pair_timeout_s=self.pair_timeout_s, out=self.out,
                                label=label, reset=not resume, hooks=hooks)
        except (RuntimeError, DeviceError) as exc:  # the arm could not go home, the world could not reset
            summary = {"success": False, "combo": cycle.combo, "shoe": self.spec.shoe_type, "seed": cycle.seed,
                       "tree": str(self.spec.path), "toppling_count": 0, "retries": 0, "robot_time_s": 0.0,
                       "wall_time_s": 0.0, "steps": [], "failure": f"could not run the pair: {exc}", "final": None,
                       "halt_reason": f"could not run the pair: {exc}"}
        self.machine.set_step(None)
        cycle.started = cycle.started or summary.get("started", True)
        cycle.attempts.append(summary)
        cycle.steps.extend(summary["steps"])
        self._report_halt(summary)
        stopped = summary.get("interrupted") is not None or summary.get("halt_reason") is not None
        if stopped and not summary["success"] and self.machine.state in RESUMABLE:
            self._note_interruption(cycle, summary)
            self._pending = cycle
        else:
            self._finish(cycle)

    def _new_cycle(self, combo: str, seed: int) -> _Cycle:
        index = self._done
        if self.recorder is not None:
            self.recorder.start_pair(index)
        if self.station.control is not None:
            combo = pick_combo(self.station, combo, seed)
        cycle_id = None
        if self.log is not None:
            cycle_id = self.log.begin_cycle(shoe_type=self.spec.shoe_type, box=self._box_name(),
                                            initial_combo=combo, run_id=self.run_id, seed=seed)
        return _Cycle(index, seed, combo, cycle_id)

    def _release_held_shoe(self) -> None:
        """A hold may have stopped the arm with a shoe in the gripper: open it there before resuming.

        The shoe falls where the arm stopped (the simulator's physics decides how it lands) and the
        resumed tree perceives and re-plans from that, rather than carrying a shoe it cannot see.
        """
        gripper = self.station.gripper
        if gripper.read_state().holding:
            gripper.command(GripperCommand(close=False), timeout=10.0)

    def _gate(self) -> str | None:
        state = self.machine.state
        if state is State.EXECUTE:
            return None
        return INTERRUPTING.get(state, f"the cell left Execute ({state.value})")

    def _tick(self, root: py_trees.behaviour.Behaviour) -> None:
        tip = root.tip()
        self.machine.set_step(None if tip is None else tip.name)
        if self.recorder is not None:
            self.recorder.tick(root)

    # ------------------------------------------------------------------------------ faults

    def _report_halt(self, summary: dict[str, Any]) -> None:
        """A guard halt (unsafe arm, device lost) is a fault of the cell, not only of the pair."""
        reason = summary.get("halt_reason")
        if reason is None:
            return
        detail = self._stop_detail()
        if detail is not None and detail not in reason:
            reason = f"{reason} ({detail})"
            summary["halt_reason"] = reason
            summary["failure"] = reason
        self.machine.fault(reason, self._severity(reason, _skill_cut_short(summary)), source="safety guard")

    def _severity(self, reason: str, moving: bool) -> Severity:
        """Emergency stop: abort. A camera lost while nothing moved: external (suspend). Else: hold."""
        if "emergency" in reason:
            return Severity.EMERGENCY
        health = self.station.health
        missing = set(health.missing_devices()) or _missing_in(reason)
        if missing and missing <= EXTERNAL_DEVICES and not moving and health.arm_problem() is None:
            return Severity.EXTERNAL
        return Severity.PROTECTIVE

    def _device_problem(self) -> tuple[str, Severity] | None:
        """Why no pair may start now (arm unsafe, device missing) and how bad, or None.

        Decided on an arm state sampled after the check began: right after an operator reset the arm
        and unheld, the newest sample of a streamed state (zenoh) can still be from before the reset.
        """
        health = self.station.health
        self._await_fresh_arm_state()
        missing = health.missing_devices()
        arm = None if "arm" in missing else health.arm_problem()
        if not missing and arm is None:
            return None
        reason = "; ".join(([f"device missing: {', '.join(missing)}"] if missing else []) + ([arm] if arm else []))
        return f"cannot run the pair: {reason}", self._severity(reason, moving=False)

    def _await_fresh_arm_state(self) -> None:
        """Wait (at most FRESH_STATE_WAIT_S) for an arm state sampled from now on (a streamed state may lag)."""
        arm = self.station.arm
        if not arm.device_present():
            return  # missing: the health check says so
        try:
            arm.read_state_since(time.time(), FRESH_STATE_WAIT_S)
        except DeviceError:
            pass  # no fresh sample: the health check reads what there is and reports it

    def _stop_detail(self) -> str | None:
        """What the arm said when it cut the last motion short (e.g. its watchdog), if it says."""
        arm = self.station.arm
        deadline = time.monotonic() + STOP_DETAIL_WAIT_S
        while arm.is_executing and time.monotonic() < deadline:
            time.sleep(0.005)  # the reply to the motion the stop cut short is on its way
        return arm.last_stop_detail or None

    # ------------------------------------------------------------------------------ the cycle's record

    def _note_interruption(self, cycle: _Cycle, summary: dict[str, Any]) -> None:
        held = self.machine.state is State.HOLDING
        why = summary.get("halt_reason") or (
            self.machine.last_fault.reason if self.machine.last_fault is not None and summary.get("interrupted")
            not in ("hold", "suspend") else f"{summary.get('interrupted')} by the operator")
        entry = {"state": (State.HELD if held else State.SUSPENDED).value, "reason": why,
                 "step": len(cycle.steps)}
        cycle.interruptions.append(entry)
        cycle.interrupted_at = time.monotonic()
        skill, result = ("hold", "held") if held else ("suspend", "suspended")
        cycle.steps.append({"skill": skill, "result": result, "message": why, "shoe_state": None})
        if cycle.cycle_id is not None:
            assert self.log is not None
            self.log.record_step(cycle.cycle_id, skill=skill, result=result, message=why)

    def _note_resume(self, cycle: _Cycle) -> None:
        waited = 0.0 if cycle.interrupted_at is None else time.monotonic() - cycle.interrupted_at
        message = f"the same pair resumed after {waited:.1f} s {cycle.interruptions[-1]['state'].lower()}"
        cycle.steps.append({"skill": "resume", "result": "resumed", "message": message, "shoe_state": None})
        if cycle.cycle_id is not None:
            assert self.log is not None
            self.log.record_step(cycle.cycle_id, skill="resume", result="resumed", message=message)

    def _abandon_pending(self) -> None:
        if self._pending is not None:
            self._finish(self._pending, f"the run ended while the cell was {self.machine.state.value}")

    def _finish(self, cycle: _Cycle, ended_by: str | None = None) -> None:
        """The pair ended (packed, failed, stopped, aborted, or left while held): one summary, one cycle."""
        self._pending = None
        self._done += 1
        self._order_done += 1
        summary = _merged(cycle, ended_by)
        self.summaries.append(summary)
        if cycle.cycle_id is not None:
            self._end_cycle(cycle.cycle_id, summary)
        if self.recorder is not None:
            self.recorder.summary(summary)
        if self.on_summary is not None:
            self.on_summary(summary)

    def _box_name(self) -> str:
        return simulated_box(self.station) or "unknown"

    def _step_ended(self, cycle: _Cycle, record: StepRecord) -> None:
        if self.recorder is not None:
            self.recorder.step(record)
        if self.log is None or cycle.cycle_id is None:
            return
        self.log.record_step(cycle.cycle_id, skill=record.skill, result=record.result, message=record.message,
                             duration_s=record.robot_time_s)

    def _end_cycle(self, cycle_id: int, summary: dict[str, Any]) -> None:
        assert self.log is not None
        self.log.end_cycle(cycle_id, outcome=_outcome(summary), failure_reason=summary["failure"],
                           retries=summary["retries"], robot_time_s=summary["robot_time_s"],
                           toppling_count=summary["toppling_count"])


def _merged(cycle: _Cycle, ended_by: str | None) -> dict[str, Any]:
    """The pair's summary over all its attempts: the last one's result, the totals of all of them."""
    last = dict(cycle.attempts[-1])
    for key in ("toppling_count", "retries"):
        last[key] = sum(int(a[key]) for a in cycle.attempts)
    for key in ("robot_time_s", "wall_time_s"):
        last[key] = round(sum(float(a[key]) for a in cycle.attempts), 3)
    last["steps"] = list(cycle.steps)
    last["perception_problems"] = [p for a in cycle.attempts for p in a.get("perception_problems", [])]
    last["interruptions"] = list(cycle.interruptions)
    if ended_by is not None:  # held or suspended, and never resumed
        last["success"] = False
        last["interrupted"] = ended_by
        last["failure"] = last.get("failure") or f"interrupted: {ended_by}"
    return last


def _outcome(summary: dict[str, Any]) -> Outcome:
    interrupted = str(summary.get("interrupted") or "")
    if summary["success"]:
        return Outcome.SUCCESS
    if interrupted.startswith("abort") or "emergency" in str(summary.get("halt_reason") or ""):
        return Outcome.ABORTED
    if interrupted:
        return Outcome.STOPPED
    return Outcome.FAILURE


def _skill_cut_short(summary: dict[str, Any]) -> bool:
    """Whether the halt cancelled a running skill (the tree records it as canceled when preempted)."""
    steps = summary.get("steps") or []
    return bool(steps) and steps[-1].get("result") == SkillStatus.CANCELED.value


def _missing_in(reason: str) -> set[str]:
    """The devices a guard's ``device missing: a, b`` reason names (when they are back already)."""
    marker = "device missing:"
    if marker not in reason:
        return set()
    names = reason.split(marker, 1)[1].split(";", maxsplit=1)[0].split("(", maxsplit=1)[0]
    return {n.strip() for n in names.split(",") if n.strip()}
