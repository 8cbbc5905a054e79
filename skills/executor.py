"""Run a checked MotionPlan on hal's Arm and Gripper and report a SkillResult.

:func:`execute_plan` blocks until the plan ends; :class:`PlanExecution` runs it on a worker
thread so a py_trees ``update()`` can poll without blocking and ``terminate()`` can cancel. Before
each motion the arm must be where the motion starts (someone else may have moved it since the
plan was made); a gripper action with ``expect_holding`` checks the gripper's report (a grasp that
caught nothing ends the plan as a postcondition failure instead of carrying air to the box). A
motion that ``touches`` something (a push across the shoe, a topple's rotation) must be felt: where
the arm reports the force its flange felt (``contact_force_n``) and it stayed below
CONTACT_FORCE_MIN_N, the plan still runs to its end (the retreat leaves the arm clear) and reports
``no_contact`` with what was expected, instead of success. A lift that ``weighs`` a shoe must be felt
too: where the arm reports its wrench, the vertical force after the lift must exceed the one before
the grasp by that much, or the plan ends there as a postcondition failure (a hold signal that says yes
on air), before it carries nothing to the box.
"""

from __future__ import annotations

import threading
import time

import numpy as np

from hal.interfaces import Arm, DeviceError, Gripper
from hal.messages import ArmMode, GripperCommand, MessageError
from hal.trajectory_limits import START_TOLERANCE
from skills.plan import ArmMotion, GripperAction, MotionPlan
from skills.results import SkillResult, SkillStatus

END_TOLERANCE = 0.02
EXECUTE_MARGIN_S = 10.0
"""Timeout margin over a motion's duration (device clock may be simulated and faster)."""
GRIPPER_TIMEOUT_S = 10.0
CANCEL_WAIT_S = 2.0
"""How long ``PlanExecution.cancel`` waits for the plan's thread to end (a gripper settling, a stop's reply)."""
CONTACT_FORCE_MIN_N = 1.0
"""The least force a motion that must touch the shoe has to be felt with. Measured in the section
simulator (docs/skills.md, "Contact sensing"): a finger that meets nothing reads 0.0-0.8 N (its own
inertia), a push or topple that moved a shoe 1.2 N (a light topple) to 7 N."""
CANCEL_RESTOP_S = 0.02
"""While waiting, the stop is sent again this often: a motion the worker sent just after the first stop
(it had checked the cancel flag a moment before) is stopped too, never left to run to its end."""


def execute_plan(
    plan: MotionPlan, arm: Arm, gripper: Gripper, cancel: threading.Event | None = None
) -> SkillResult:
    """Run ``plan`` step by step; returns success or the first failure (nothing raises for device trouble)."""
    elapsed = 0.0
    untouched: str | None = None  # the first motion that should have touched something and did not
    unloaded_fz: float | None = None  # the flange's vertical force before the last grasp (None: not measured)

    def result(status: SkillStatus, message: str) -> SkillResult:
        return SkillResult(status, f"{plan.skill}: {message}" if message else plan.skill, elapsed)

    for i, step in enumerate(plan.steps):
        if cancel is not None and cancel.is_set():
            return result(SkillStatus.CANCELED, f"canceled before step {i} ({step.purpose})")
        if isinstance(step, ArmMotion):
            try:
                state = arm.read_state()
            except DeviceError as exc:
                return result(
                    SkillStatus.EXECUTION_FAILURE, f"step {i} ({step.purpose}): cannot read the arm: {exc}"
                )
            gap = float(np.max(np.abs(np.asarray(state.q) - step.segment.q[0])))
            if gap > START_TOLERANCE:
                return result(
                    SkillStatus.EXECUTION_FAILURE,
                    f"step {i} ({step.purpose}): the arm is {gap:.3f} rad away from where the motion starts",
                )
            try:
                final = arm.execute(step.trajectory, timeout=step.duration + EXECUTE_MARGIN_S)
            except (DeviceError, MessageError, TimeoutError) as exc:
                elapsed += _time_moved(arm, state.stamp, step.duration)
                if cancel is not None and cancel.is_set():
                    return result(SkillStatus.CANCELED, f"canceled during step {i} ({step.purpose})")
                return result(SkillStatus.EXECUTION_FAILURE, f"step {i} ({step.purpose}): {exc}")
            elapsed += step.duration
            if cancel is not None and cancel.is_set():
                return result(SkillStatus.CANCELED, f"canceled during step {i} ({step.purpose})")
            if final.mode not in (ArmMode.IDLE, ArmMode.MOVING):
                return result(
                    SkillStatus.EXECUTION_FAILURE,
                    f"step {i} ({step.purpose}): arm ended in mode {final.mode}",
                )
            miss = float(np.max(np.abs(np.asarray(final.q) - step.segment.q[-1])))
            if miss > END_TOLERANCE:
                return result(
                    SkillStatus.EXECUTION_FAILURE,
                    f"step {i} ({step.purpose}): the arm stopped {miss:.3f} rad short of the end",
                )
            if step.weighs > 0.0 and final.wrench is not None and unloaded_fz is not None:
                weight = unloaded_fz - float(final.wrench[2])  # a held weight pulls the flange down: fz drops
                if weight < step.weighs:
                    return result(SkillStatus.POSTCONDITION_FAILURE,
                                  f"step {i} ({step.purpose}): the flange feels {weight:.1f} N of load, a held shoe "
                                  f"weighs at least {step.weighs:g} N: the gripper holds nothing")
            felt = final.contact_force_n
            if step.touches and felt is not None and felt < CONTACT_FORCE_MIN_N and untouched is None:
                untouched = (f"step {i} ({step.purpose}) touched nothing: the flange felt at most {felt:.1f} N, "
                             f"expected at least {CONTACT_FORCE_MIN_N:g} N from {step.touches}")
        elif isinstance(step, GripperAction):
            if step.close and step.expect_holding:
                try:
                    wrench = arm.read_state().wrench
                except DeviceError:
                    wrench = None
                unloaded_fz = None if wrench is None else float(wrench[2])
            try:
                gs = gripper.command(GripperCommand(step.close, step.pressure), timeout=GRIPPER_TIMEOUT_S)
            except (DeviceError, MessageError, TimeoutError) as exc:
                return result(SkillStatus.EXECUTION_FAILURE, f"step {i} ({step.purpose}): gripper: {exc}")
            elapsed += step.duration
            if step.expect_holding is not None and gs.holding != step.expect_holding:
                what = "holds nothing" if step.expect_holding else "still holds something"
                return result(
                    SkillStatus.POSTCONDITION_FAILURE, f"step {i} ({step.purpose}): the gripper {what}"
                )
        else:  # pragma: no cover - the plan type admits nothing else
            return result(SkillStatus.EXECUTION_FAILURE, f"step {i}: unknown step {step!r:.60}")
    if untouched is not None:
        return result(SkillStatus.NO_CONTACT, untouched)
    return result(SkillStatus.SUCCESS, "")


def _time_moved(arm: Arm, started_stamp: float, duration: float) -> float:
    """Robot time a motion cut short took: the arm clock's advance since it started, at most its duration."""
    try:
        now = arm.read_state().stamp
    except DeviceError:
        return 0.0
    return float(min(max(now - started_stamp, 0.0), duration))


class PlanExecution:
    """A plan running on a worker thread: start(), poll() (None while running), cancel()."""

    def __init__(self, plan: MotionPlan, arm: Arm, gripper: Gripper) -> None:
        self.plan = plan
        self.arm = arm
        self.gripper = gripper
        self._cancel = threading.Event()
        self._result: SkillResult | None = None
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        """Begin running the plan; raises RuntimeError if started twice."""
        if self._thread is not None:
            raise RuntimeError("this PlanExecution was already started; make a new one")
        self._thread = threading.Thread(target=self._run, name=f"skill-{self.plan.skill}", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        try:
            res = execute_plan(self.plan, self.arm, self.gripper, self._cancel)
        except Exception as exc:  # a bug must still end the execution with a value
            res = SkillResult(SkillStatus.EXECUTION_FAILURE, f"{self.plan.skill}: executor error: {exc!r}")
        self._result = res

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def poll(self) -> SkillResult | None:
        """The result once the plan has ended, else None (never blocks)."""
        if self._thread is None:
            return None
        if self._thread.is_alive():
            return None
        return self._result

    def wait(self, timeout: float | None = None) -> SkillResult | None:
        """Block up to ``timeout`` s for the result (for scripts and tests)."""
        if self._thread is not None:
            self._thread.join(timeout)
        return self.poll()

    def cancel(self, timeout: float = CANCEL_WAIT_S) -> bool:
        """Stop the plan and the arm now; returns True once the plan has ended (within ``timeout``).

        No further step starts; the arm is told to stop at once and again every CANCEL_RESTOP_S
        until the worker has ended, so a motion sent in the instant between the worker's last look
        at the cancel flag and the first stop is halted too. Blocks for as long as the arm takes to
        halt (one control cycle and a reply) or a running gripper action to settle. Safe to call
        twice or before start(); False means the worker is still running after ``timeout`` (the
        caller reports that: the arm may not have halted).
        """
        self._cancel.set()
        thread = self._thread
        if thread is None:
            return True
        deadline = time.monotonic() + timeout
        while thread.is_alive():
            try:
                self.arm.stop()
            except DeviceError:
                pass  # the arm is gone: its motion fails and the worker reports it
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return False
            thread.join(min(CANCEL_RESTOP_S, remaining))
        return True
