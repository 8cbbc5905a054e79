"""One pair, end to end: reset the simulated world, run the packing tree to its end, summarise.

:func:`pack_pair` is what ``cell run`` and ``cell bench`` run per pair; its return value is the JSON
object of DESIGN.md "Command line". A :class:`PairHooks` lets the runtime gate every tick (PackML:
the tree is ticked only in Execute), see the running leaf and log each step as it ends.
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import IO, TYPE_CHECKING, Any, Protocol

import numpy as np
import py_trees

from behaviours import decisions
from behaviours.perceive import PerceptionSource, expect_pair
from behaviours.world_model import PackParams, PackProgress, StepRecord, install_services
from cell.runtime.contracts import RunningSkill, SkillRunner, Station
from domain.catalogue.loader import ShoeModel, load_shoe
from domain.perceived import Perception
from hal.interfaces import DeviceError
from perception.prior import ShoePrior
from skills.plan import MotionPlan
from skills.registry import SKILLS
from skills.results import MotionInterrupted
from trees.builder import build_tree
from trees.loader import TreeSpec

if TYPE_CHECKING:
    from hal.sim.world import CellWorld

Status = py_trees.common.Status
PAIR_TIMEOUT_S = 600.0
TICK_WAIT_S = 0.005
"""While a skill runs on its thread, the tree is ticked when it ends or after this long (wall time), whichever
comes first: the guard and the gate are still looked at every few ms, but a fast (simulated) skill is not
polled hundreds of times, each tick taking the interpreter from the thread that moves the arm."""
PERCEIVE_WAIT_S = 0.02
"""The same while a perception runs (nothing moves then: the gate is looked at every 20 ms)."""
IDLE_TICK_S = 0.001
"""Between ticks when no skill is running (a leaf waiting on something else)."""

STAGES: dict[str, str] = {name: str(spec.stage) for name, spec in SKILLS.items()}
SKILL_COLUMN = max(len(name) for name in SKILLS)
"""Width of the progress lines' skill column: the longest skill name."""
"""Stage of the paper's planner each skill belongs to (skills.registry; for the progress a person reads)."""


@dataclass
class PairHooks:
    """Optional calls into the runtime during a pair (each must return quickly).

    ``gate()``: None while the tree may be ticked, else the reason to interrupt the pair now (the
    running skill is cancelled, the arm stopped). ``tick(root)``: after every tick. ``step(record)``:
    once per skill that ended, in order. ``planned(plan)``: each plan a skill is about to execute.
    """

    gate: Callable[[], str | None] | None = None
    tick: Callable[[py_trees.behaviour.Behaviour], None] | None = None
    step: Callable[[StepRecord], None] | None = None
    planned: Callable[[MotionPlan], object] | None = None
    """Called with each checked plan just before the skill starts executing it."""


class PairRecorder(Protocol):
    """What the pair loop hands a recorder (:class:`cell.tools.record.Recorder`) as a pair runs."""

    def tree(self, root: py_trees.behaviour.Behaviour, label: str) -> object: ...

    def section(self, world: CellWorld, label: str) -> object: ...


def simulated_shoe(station: Station) -> str | None:
    """The shoe type a simulated station holds (its world control's info); None on a real station, which
    packs whatever is fed."""
    control = station.control
    return None if control is None else str(control.info()["shoe"])


def simulated_box(station: Station) -> str | None:
    """The box type a simulated station holds (its world control's info); None on a real station."""
    control = station.control
    return None if control is None else str(control.info().get("box") or "unknown")


def pick_combo(station: Station, combo: str, seed: int) -> str:
    """``combo``, or for ``random`` one the simulated station can set up, drawn from ``seed``."""
    if combo != "random":
        return combo
    if station.control is None:
        raise ValueError("combo 'random' needs a simulated station (a real one packs what it is fed)")
    rng = np.random.default_rng(seed)
    return str(rng.choice(station.control.combos()))


def pack_pair(station: Station, spec: TreeSpec, combo: str, seed: int, quiet: bool = True, *,
              recorder: PairRecorder | None = None, pair_timeout_s: float = PAIR_TIMEOUT_S, out: IO[str] | None = None,
              label: str = "pair", reset: bool = True, hooks: PairHooks | None = None) -> dict[str, Any]:
    """Reset the world (simulated station), run the tree to its end and return the pair's JSON summary.

    ``quiet=False`` prints progress per stage and step to ``out`` (default stdout). On a station
    without world control (real devices) nothing is reset: ``combo`` is reported as given and
    ``final`` is null. ``reset=False`` resumes the pair on the table as it is (after a hold). When
    ``hooks.gate`` closes, the pair ends at once with ``interrupted`` = the reason: the tree is
    stopped, which cancels the running skill and halts the arm before this returns, and the step it
    cut short is reported like any other. If the gate closes during the home move before the pair,
    the summary says ``started`` False (the world was not reset). Raises RuntimeError if the arm cannot
    be sent home first and DeviceError if the world cannot be reset.
    """
    out = out if out is not None else sys.stdout
    hooks = hooks or PairHooks()
    control = station.control
    started = time.monotonic()
    try:  # a pair starts with the arm at home, wherever the last pair left it
        station.skills.home(interrupted=hooks.gate)
    except MotionInterrupted as exc:
        return _not_started(spec, combo, seed, str(exc), time.monotonic() - started)
    if control is not None and reset:
        combo = pick_combo(station, combo, seed)
        control.reset(combo, seed)
    py_trees.blackboard.Blackboard.clear()
    _expect_pair(station.perception, spec)
    work = _PairWork(station.skills, station.perception, hooks.planned)
    progress: PackProgress = install_services(params=spec.params, perception_source=work.perception,
                                              skills=work.skills, health=station.health)
    root = build_tree(spec)
    tree = py_trees.trees.BehaviourTree(root)
    # No setup timeout: py_trees implements it with a signal, which only the main thread may use, and
    # the runtime may run pairs on another thread; the leaves' setup() does no I/O.
    tree.setup(timeout=py_trees.common.Duration.INFINITE)
    if not quiet:
        print(f"{label}: {spec.shoe_type}, {combo}, seed {seed}", file=out, flush=True)
    world = station.local_world
    last_episode = None if world is None else world.last_result
    shown = judged = switched = 0

    def report_steps() -> None:
        nonlocal shown, judged, switched, last_episode
        if not quiet:  # what the perception after a step made of it: its goal achieved or missed
            while judged < shown and progress.steps[judged].goal is not None:
                step = progress.steps[judged]
                print(f"  {'':<14} {'':<{SKILL_COLUMN}} goal {step.goal}", file=out, flush=True)
                judged += 1
            for change in progress.fallbacks[switched:]:  # a strategy change the misses called for
                print(f"  {'':<14} {'':<{SKILL_COLUMN}} strategy: {change}", file=out, flush=True)
            switched = len(progress.fallbacks)
            if judged < shown and progress.steps[judged].skill == decisions.GO_HOME:
                judged += 1  # the go-home has no goal to judge
        for step in progress.steps[shown:]:
            if hooks.step is not None:
                hooks.step(step)
            if not quiet:
                shoe = f" shoe {step.shoe_state}" if step.shoe_state else ""
                said = "executed" if step.result == "success" else step.result  # the motion, not the goal
                print(f"  {STAGES.get(step.skill, ''):<14} {step.skill:<{SKILL_COLUMN}} {said:<22} "
                      f"robot {step.robot_time_s:5.1f} s{shoe}  {step.message}".rstrip(), file=out, flush=True)
            if recorder is not None:
                recorder.tree(root, f"{step.skill}: {step.result}")
                episode = None if world is None else world.last_result
                if world is not None and episode is not None and episode is not last_episode:
                    recorder.section(world, step.skill)
                    last_episode = episode
        shown = len(progress.steps)

    interrupted: str | None = None
    outcome = Status.INVALID
    try:
        while root.status not in (Status.SUCCESS, Status.FAILURE):
            if time.monotonic() - started > pair_timeout_s:
                progress.give_up_reason = f"the pair took longer than {pair_timeout_s} s"
                break
            if hooks.gate is not None and (interrupted := hooks.gate()) is not None:
                break
            tree.tick()
            if hooks.tick is not None:
                hooks.tick(root)
            report_steps()
            work.wait()
    finally:
        outcome = root.status
        # py_trees' interrupt() and shutdown() never call terminate(): stopping the root does, so a running
        # skill is cancelled here and the arm halted before the pair ends (an operator's hold, a timeout,
        # an exception, Ctrl-C).
        root.stop(Status.INVALID)
        tree.shutdown()
    report_steps()  # the step the stop cut short
    final, unavailable = None, None
    if control is not None:
        try:
            final = control.dump()
        except DeviceError as exc:  # the simulated station went away: report the pair without ground truth
            unavailable = f"ground truth unavailable: {exc}"
    packed = bool(final["checks"].get("packed")) if final is not None else control is None
    success = interrupted is None and outcome is Status.SUCCESS and packed
    if interrupted is not None:
        failure: str | None = f"interrupted: {interrupted}"
    else:
        failure = None if success else (progress.failure or unavailable
                                        or "the tree ended but the simulator's checks fail")
    summary = {"success": success, "combo": combo, "shoe": spec.shoe_type, "seed": seed, "tree": str(spec.path),
               "toppling_count": progress.toppling_count, "retries": progress.retries,
               "robot_time_s": round(sum(s.robot_time_s for s in progress.steps), 3),
               "wall_time_s": round(time.monotonic() - started, 3),
               "steps": [s.to_json() for s in progress.steps], "fallbacks": list(progress.fallbacks),
               "failure": failure, "final": final,
               "perception_problems": list(progress.perception_problems)}
    if interrupted is not None:
        summary["interrupted"] = interrupted
    if progress.halt_reason is not None:
        summary["halt_reason"] = progress.halt_reason
    if not quiet:
        _print_pair(summary, out)
    return summary


def _not_started(spec: TreeSpec, combo: str, seed: int, reason: str, wall_s: float) -> dict[str, Any]:
    """The summary of a pair interrupted during the home move before it: nothing of it ran."""
    return {"success": False, "combo": combo, "shoe": spec.shoe_type, "seed": seed, "tree": str(spec.path),
            "toppling_count": 0, "retries": 0, "robot_time_s": 0.0, "wall_time_s": round(wall_s, 3), "steps": [],
            "failure": f"interrupted: {reason}", "final": None, "interrupted": reason, "started": False}


def shoe_file_for(spec: TreeSpec) -> ShoeModel | None:
    """The shoe type a tree packs: the catalogue's of its ``shoe_type``, else a shoe file of that name
    beside the tree file (a type added as data keeps its files together, docs/new-shoe-type.md), else None."""
    for where in (spec.shoe_type, spec.path.parent / f"{spec.shoe_type}.yaml"):
        try:
            return load_shoe(where)
        except (KeyError, FileNotFoundError, ValueError):
            continue
    return None


def _expect_pair(source: PerceptionSource, spec: TreeSpec) -> None:
    """Tell a perception source that can use it that a pair of the tree's type starts (perception.prior,
    perception.split); a type whose shoe file is not found is perceived without its prior."""
    model = shoe_file_for(spec)
    expect_pair(source, None if model is None else ShoePrior.from_model(model))


class _PairWork:
    """What runs beside the tree during one pair: the skill it started last and the perception under way.

    ``skills`` and ``perception`` wrap the station's backends for the tree; ``wait()`` is the pair
    loop's pause between ticks: until the running skill (its ``wait``, a thread join) or the
    perception under way ends, at most TICK_WAIT_S or PERCEIVE_WAIT_S; IDLE_TICK_S when neither runs.
    """

    def __init__(self, skills: SkillRunner, perception: PerceptionSource,
                 planned: Callable[[MotionPlan], object] | None = None) -> None:
        self.skills = _StartedSkills(skills, planned)
        self.perception = _TimedPerception(perception)

    def wait(self) -> None:
        execution = self.skills.running
        if execution is not None:
            execution.wait(TICK_WAIT_S)
        elif not self.perception.wait(PERCEIVE_WAIT_S):
            time.sleep(IDLE_TICK_S)


class _StartedSkills:
    """The station's skill backend, remembering the execution it started last (while it runs)."""

    def __init__(self, skills: SkillRunner, planned: Callable[[MotionPlan], object] | None = None) -> None:
        self._skills = skills
        self._planned = planned
        self._last: RunningSkill | None = None

    def plan(self, step: decisions.Step, perception: Perception, params: PackParams) -> MotionPlan:
        return self._skills.plan(step, perception, params)

    def start(self, plan: MotionPlan) -> RunningSkill:
        if self._planned is not None:
            self._planned(plan)
        execution = self._skills.start(plan)
        self._last = execution
        return execution

    def home(self, speed_scale: float = 0.5, tolerance: float = 1e-3, *,
             interrupted: Callable[[], str | None] | None = None) -> float:
        return self._skills.home(speed_scale, tolerance, interrupted=interrupted)

    @property
    def running(self) -> RunningSkill | None:
        """The last started execution while it runs and can be waited for, else None."""
        execution = self._last
        return execution if execution is not None and execution.running else None


class _TimedPerception:
    """The perception source, with an event for the call under way (it runs on the Perceive leaf's worker)."""

    def __init__(self, source: PerceptionSource) -> None:
        self._source = source
        self._under_way: threading.Event | None = None

    def perceive(self) -> Perception:
        done = self._under_way = threading.Event()
        try:
            return self._source.perceive()
        finally:
            done.set()

    def wait(self, timeout: float) -> bool:
        """Wait up to ``timeout`` for the perception under way; False (at once) when none is."""
        done = self._under_way
        if done is None or done.is_set():
            return False
        done.wait(timeout)
        return True


def _print_pair(summary: dict[str, Any], out: IO[str]) -> None:
    outcome = "packed" if summary["success"] else f"NOT packed: {summary['failure']}"
    print(f"  => {outcome}; {summary['toppling_count']} topples, {summary['retries']} retries, "
          f"robot {summary['robot_time_s']:.1f} s, wall {summary['wall_time_s']:.1f} s", file=out, flush=True)
    if summary["final"] is not None:
        checks = summary["final"]["checks"]
        print("     checks: " + ", ".join(f"{k} {'yes' if v else 'NO'}" for k, v in checks.items() if k != "packed"),
              file=out, flush=True)


